"""Whole trajectories of gimbal_rs.simulate against scipy DOP853 on the sympy reference."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sympy")
pytest.importorskip("scipy")

from scipy.integrate import solve_ivp  # noqa: E402

import gimbal_rs  # noqa: E402
from gimbal_rs import profiles as P  # noqa: E402
from gimbal_rs import reference as ref  # noqa: E402
from gimbal_rs.base import FixedBase, ForceDrivenBase, PrescribedBase  # noqa: E402
from gimbal_rs.params import GimbalParams, box_inertia, cylinder_inertia  # noqa: E402

SIM = dict(rtol=1e-10, atol=1e-12)
REF = dict(method="DOP853", rtol=1e-12, atol=1e-12)


def _unbalanced_with_inertia(**kw):
    """The default (unbalanced) gimbal with the balanced preset's rigid-body inertias."""
    p = GimbalParams()
    return GimbalParams(
        Ic=box_inertia(p.mc, p.Lcam, 0.07, p.Hcam),
        I2=cylinder_inertia(p.m2, 0.025, 0.03, axis="x"),
        I3=cylinder_inertia(p.m3, 0.025, 0.03, axis="z"),
        **kw,
    )


def _reference(p, base, q0, qd0, t_eval, torques=None, breaks=()):
    """scipy DOP853 on the reference, restarted at the discontinuities in ``breaks``."""
    fun = ref.rhs(p, base, torques)
    y = np.concatenate([q0, qd0]).astype(float)
    t0, t1 = float(t_eval[0]), float(t_eval[-1])
    edges = [t0, *[b for b in breaks if t0 < b < t1], t1]
    out = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = k == len(edges) - 2
        mask = (t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))
        te = t_eval[mask] if last else np.append(t_eval[mask], b)
        sol = solve_ivp(fun, (a, b), y, t_eval=te, **REF)
        assert sol.success, sol.message
        out.append(sol.y if last else sol.y[:, :-1])
        y = sol.y[:, -1]
    return np.concatenate(out, axis=1)


def _compare(res, yref, n, q_tol, qd_tol):
    assert res.success, res.message
    assert res.y.shape == yref.shape
    dq = np.max(np.abs(res.y[:n] - yref[:n]))
    dqd = np.max(np.abs(res.y[n:] - yref[n:])) / np.max(np.abs(yref[n:]))
    assert dq <= q_tol, f"max |q_rust - q_ref| = {dq:.3e}"
    assert dqd <= qd_tol, f"max |qd_rust - qd_ref| / max|qd_ref| = {dqd:.3e}"


def test_fixed_base_release_matches_reference():
    p = _unbalanced_with_inertia(damping=[0.002, 0.003, 0.001])
    base = FixedBase(0.35)
    q0, qd0 = np.array([0.2, 1.1, -0.4]), np.array([0.0, 0.0, 0.0])
    t = np.linspace(0.0, 1.0, 51)
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 1.0), base=base, t_eval=t, **SIM)
    np.testing.assert_allclose(res.t, t, rtol=0, atol=1e-14)
    _compare(res, _reference(p, base, q0, qd0, t), 3, 1e-7, 1e-7)
    np.testing.assert_allclose(res.q, res.y[:3].T, rtol=0, atol=0)
    np.testing.assert_allclose(res.qd, res.y[3:].T, rtol=0, atol=0)


def test_point_mass_release_matches_reference():
    """The report's point-mass model (no inertia tensors), unbalanced."""
    p = GimbalParams()
    q0, qd0 = np.array([0.5, 0.9, 0.3]), np.array([0.5, -0.5, 1.0])
    t = np.linspace(0.0, 1.0, 51)
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 1.0), t_eval=t, **SIM)
    _compare(res, _reference(p, FixedBase(), q0, qd0, t), 3, 1e-7, 1e-7)


def test_force_driven_step_force_and_sine_tilt_match_reference():
    p = _unbalanced_with_inertia(damping=[0.001, 0.001, 0.001])
    base = ForceDrivenBase(force=P.step(0.3, 2.0), theta=P.sine(0.3, 0.8, offset=0.1))
    q0, qd0 = np.array([0.1, 0.8, 0.2, 0.0]), np.array([0.3, 0.0, -0.2, 0.1])
    t = np.linspace(0.0, 1.0, 51)
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 1.0), base=base, t_eval=t, **SIM)
    assert res.q.shape == (51, 4)
    _compare(res, _reference(p, base, q0, qd0, t, breaks=(0.3,)), 4, 1e-7, 1e-7)


def test_prescribed_six_dof_shake_matches_reference():
    p = _unbalanced_with_inertia(damping=[0.003, 0.003, 0.003])
    base = PrescribedBase(
        px=P.sine(0.02, 3.0),
        py=P.sine(0.015, 2.3, 0.5),
        pz=P.sum_of_sines([0.01, 0.005], [1.7, 4.1]),
        roll=P.sine(0.1, 1.9, 0.2),
        pitch=P.sine(0.15, 1.1, offset=0.05),
        yaw=P.sine(0.2, 0.7, 1.0),
    )
    q0, qd0 = np.array([0.0, 0.6, 0.0]), np.zeros(3)
    t = np.linspace(0.0, 1.5, 61)
    torques = [P.sine(0.01, 2.0), 0.0, P.sine(-0.005, 1.0)]
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 1.5), base=base, t_eval=t, torques=torques, **SIM)
    _compare(res, _reference(p, base, q0, qd0, t, torques=torques), 3, 1e-7, 1e-7)


@pytest.mark.slow
def test_balanced_preset_long_horizon_matches_reference():
    """The balanced preset released from rest on a tilted base: regular motion, 10 s."""
    p = GimbalParams.balanced()
    base = FixedBase(0.3)
    q0, qd0 = np.array([0.3, 0.5, 0.0]), np.zeros(3)
    t = np.linspace(0.0, 10.0, 201)
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 10.0), base=base, t_eval=t, **SIM)
    _compare(res, _reference(p, base, q0, qd0, t), 3, 1e-6, 1e-6)
    e = res.E - res.E[0]
    assert np.max(np.abs(e)) <= 1e-8 * np.max(res.T)


def test_outputs_are_consistent_with_the_reference_at_each_state():
    """qdd, T, V, E, positions, camera direction and the joint forces at the simulated states."""
    p = _unbalanced_with_inertia(damping=[0.002, 0.002, 0.002])
    base = PrescribedBase(px=P.sine(0.02, 2.0), roll=P.sine(0.1, 1.0), pz=P.sine(0.01, 3.0))
    t = np.linspace(0.0, 0.5, 11)
    res = gimbal_rs.simulate(
        p, [0.3, 0.9, -0.2], [0.1, 0.2, -0.3], (0.0, 0.5), base=base, t_eval=t, **SIM
    )
    g = np.array([0.0, 0.0, p.g])
    for i, ti in enumerate(res.t):
        q, qd, qdd = res.q[i], res.qd[i], res.qdd[i]
        m = ref.mass_matrix(p, q, t=ti, base=base)
        f = ref.forcing(p, q, qd, t=ti, base=base)
        np.testing.assert_allclose(qdd, np.linalg.solve(m, f), rtol=1e-9, atol=1e-9)
        big_t, big_v = ref.energy(p, q, qd, t=ti, base=base)
        np.testing.assert_allclose(
            [res.T[i], res.V[i], res.E[i]], [big_t, big_v, big_t + big_v], rtol=1e-10, atol=1e-13
        )
        k = ref.kinematics(p, q, qd, t=ti, base=base)
        for name in ("p1", "p2", "p3", "pc"):
            np.testing.assert_allclose(getattr(res, name)[i], k[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.d[i], k["R_C"][:, 0], rtol=0, atol=1e-12)

        # Inertial accelerations by differentiating the reference velocities along the motion.
        def vel(s, q=q, qd=qd, qdd=qdd, ti=ti):
            kk = ref.kinematics(
                p, q + s * qd + 0.5 * s * s * qdd, qd + s * qdd, t=ti + s, base=base
            )
            return np.array([kk["v2"], kk["v3"], kk["vc"]])

        h = 1e-4
        acc = (-vel(2 * h) + 8 * vel(h) - 8 * vel(-h) + vel(-2 * h)) / (12 * h)
        f_c = p.mc * (acc[2] + g)
        f_a2 = p.m3 * (acc[1] + g) + f_c
        f_a1 = p.m2 * (acc[0] + g) + f_a2
        scale = p.total_mass * p.g
        np.testing.assert_allclose(res.F_cam[i], k["R_C"].T @ f_c, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(res.F_C[i], k["R_C"].T @ f_c, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(res.F_A2[i], k["R_B"].T @ f_a2, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(res.F_A1[i], k["R_A"].T @ f_a1, rtol=0, atol=1e-6 * scale)


def test_energy_is_conserved_on_a_fixed_base():
    p = _unbalanced_with_inertia()
    base = FixedBase(0.5)
    q0, qd0 = np.array([0.4, 1.2, -0.8]), np.array([1.0, -2.0, 3.0])
    res = gimbal_rs.simulate(
        p, q0, qd0, (0.0, 5.0), base=base, t_eval=np.linspace(0, 5.0, 101), **SIM
    )
    assert res.success
    e0 = sum(ref.energy(p, q0, qd0, base=base))
    scale = np.max(res.T)  # the energy does move between T and V:
    assert np.ptp(res.T) > 0.5 * scale
    assert abs(res.E[0] - e0) <= 1e-12 * abs(e0)
    assert np.max(np.abs(res.E - e0)) <= 1e-8 * scale


def _px(p, base, res):
    """Linear momentum along i: sum_i m_i v_i . i, from the reference's velocities."""
    masses = (p.m1, p.m2, p.m3, p.mc)
    out = []
    for ti, q, qd in zip(res.t, res.q, res.qd, strict=True):
        k = ref.kinematics(p, q, qd, t=ti, base=base)
        out.append(sum(m * k[v][0] for m, v in zip(masses, ("v1", "v2", "v3", "vc"), strict=True)))
    return np.array(out)


def test_momentum_along_i_is_conserved_without_force():
    p = _unbalanced_with_inertia(damping=[0.01, 0.01, 0.01])
    base = ForceDrivenBase(force=0.0, theta=0.4)
    q0, qd0 = np.array([0.2, 1.0, 0.3, 0.0]), np.array([1.0, -1.0, 2.0, 0.2])
    res = gimbal_rs.simulate(
        p, q0, qd0, (0.0, 3.0), base=base, t_eval=np.linspace(0, 3.0, 61), **SIM
    )
    assert res.success
    px = _px(p, base, res)
    scale = p.total_mass * np.max(np.abs(res.qd))
    assert np.max(np.abs(px - px[0])) <= 1e-9 * scale
    assert np.ptp(res.qd[:, 3]) > 1e-2 * np.max(np.abs(res.qd[:, 3]))  # the base does move


@pytest.mark.parametrize("theta", [0.3, P.sine(0.3, 0.7, offset=0.1)], ids=["const", "sine"])
def test_momentum_gained_equals_the_impulse(theta):
    """d/dt (sum m_i v_i . i) = F(t): x is cyclic, even under a prescribed tilt."""
    p = _unbalanced_with_inertia(damping=[0.01, 0.0, 0.02])
    a, fr, ph = 1.5, 1.3, 0.4
    force = P.sine(a, fr, ph) + P.step(0.8, 0.5)
    base = ForceDrivenBase(force=force, theta=theta)
    q0, qd0 = np.array([0.2, 1.0, 0.3, 0.0]), np.array([0.5, -1.0, 1.0, 0.0])
    t = np.linspace(0.0, 2.0, 41)
    res = gimbal_rs.simulate(p, q0, qd0, (0.0, 2.0), base=base, t_eval=t, **SIM)
    assert res.success
    w = 2 * np.pi * fr
    impulse = a / w * (np.cos(ph) - np.cos(w * res.t + ph)) + 0.5 * np.clip(res.t - 0.8, 0, None)
    px = _px(p, base, res)
    np.testing.assert_allclose(px - px[0], impulse, rtol=0, atol=1e-8 * np.max(np.abs(impulse)))


def test_lock_index_is_a_measure_of_the_camera_rate_jacobian():
    """lock_index is |det J_w| or the smallest singular value of w_C = J_w q' (docs/MODEL.md), with
    J_w built from the reference's angular velocities."""
    p = _unbalanced_with_inertia()
    base = FixedBase(0.2)
    res = gimbal_rs.simulate(
        p,
        [0.1, 0.4, 0.2],
        [1.0, 3.0, -1.0],
        (0.0, 1.0),
        t_eval=np.linspace(0, 1.0, 21),
        base=base,
        **SIM,
    )
    assert res.success
    assert res.q[:, 1].min() < 0.0 < res.q[:, 1].max()  # phi passes through the lock at 0
    dets, svals = [], []
    for q in res.q:
        cols = []
        for k in range(3):
            kk = ref.kinematics(p, q, np.eye(3)[k], base=base)
            cols.append(kk["R_C"] @ kk["w_C"])
        jw = np.array(cols).T
        dets.append(abs(np.linalg.det(jw)))
        svals.append(np.linalg.svd(jw, compute_uv=False).min())
    li = np.asarray(res.lock_index)
    assert np.allclose(li, dets, rtol=0, atol=1e-12) or np.allclose(li, svals, rtol=0, atol=1e-12)


def test_balanced_point_mass_camera_is_refused():
    """The reference's M has a zero psi row here; the simulator must say so, naming psi."""
    p = GimbalParams(L2a=GimbalParams().L1a, camera_offset=[0.0, 0.0, GimbalParams().L2b])
    with pytest.raises(gimbal_rs.SingularMassMatrixError, match="psi") as err:
        gimbal_rs.simulate(p, [0.3, 0.5, 0.2], [0.0, 0.0, 0.0], (0.0, 1.0))
    assert err.value.coordinate == "psi"
