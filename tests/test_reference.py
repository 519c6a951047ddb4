"""The sympy reference (gimbal_rs.reference) checked on its own, against plain-numpy kinematics."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sympy")
pytest.importorskip("scipy")

from scipy.integrate import solve_ivp  # noqa: E402

from gimbal_rs import profiles as P  # noqa: E402
from gimbal_rs import reference as ref  # noqa: E402
from gimbal_rs.base import FixedBase, ForceDrivenBase, PrescribedBase  # noqa: E402
from gimbal_rs.params import GimbalParams  # noqa: E402

# -- independent plain-numpy forward kinematics, written from docs/MODEL.md -----------------------


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose(p, q, t, base):
    if base.kind == "fixed":
        return np.array([0.0, 0.0, p.h0]), _ry(base.theta)
    if base.kind == "force":
        return np.array([q[3], 0.0, p.h0]), _ry(float(base.theta(t)))
    v = {c: float(getattr(base, c)(t)) for c in ("px", "py", "pz", "roll", "pitch", "yaw")}
    p_h = np.array([v["px"], v["py"], p.h0 + v["pz"]])
    return p_h, _rz(v["yaw"]) @ _ry(v["pitch"]) @ _rx(v["roll"])


def _fk(p, q, t, base):
    """(positions (4, 3) of m1 m2 m3 mc, rotations (3, 3, 3) of A B C)."""
    p_h, r_h = _pose(p, q, t, base)
    r_a = r_h @ _rz(q[0])
    r_b = r_a @ _rx(q[1])
    r_c = r_b @ _rz(q[2])
    p1 = p_h
    p2 = p1 + r_a @ np.array([p.L1a, 0.0, p.L1b])
    p3 = p2 + r_b @ np.array([-p.L2a, 0.0, -p.L2b])
    pc = p3 + r_c @ np.asarray(p.camera_offset)
    return np.array([p1, p2, p3, pc]), np.array([r_a, r_b, r_c])


def _d4(fun, h):
    """Fourth-order central difference of fun(s) at s = 0."""
    return (-fun(2 * h) + 8 * fun(h) - 8 * fun(-h) + fun(-2 * h)) / (12 * h)


def _vee(w: np.ndarray) -> np.ndarray:
    return np.array([w[2, 1], w[0, 2], w[1, 0]])


def _masses(p):
    return np.array([p.m1, p.m2, p.m3, p.mc])


def _tensors(p):
    return [np.asarray(p.I2), np.asarray(p.I3), np.asarray(p.Ic)]


def _energy_numpy(p, q, qd, t, base, h=1e-4):
    """T and V with velocities and body rates by finite differences along the path in time."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)

    def path(s):
        pos, rot = _fk(p, q + s * qd, t + s, base)
        return np.concatenate([pos.ravel(), rot.ravel()])

    pos, rot = _fk(p, q, t, base)
    dv = _d4(path, h)
    vel = dv[:12].reshape(4, 3)
    rdot = dv[12:].reshape(3, 3, 3)
    big_t = 0.5 * float(np.sum(_masses(p) * np.sum(vel**2, axis=1)))
    for r, rd, inertia in zip(rot, rdot, _tensors(p), strict=True):
        w = _vee(r.T @ rd)
        big_t += 0.5 * float(w @ inertia @ w)
    big_v = p.g * float(_masses(p) @ pos[:, 2])
    return big_t, big_v


def _mass_matrix_numpy(p, q, t, base, h=1e-5):
    """sum m J^T J + Jw^T I Jw with J, Jw from finite differences of positions and rotations."""
    q = np.asarray(q, float)
    n = q.size
    mm = np.zeros((n, n))
    jac = np.zeros((4, 3, n))
    jw = np.zeros((3, 3, n))
    pos0, rot0 = _fk(p, q, t, base)
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0

        def path(s, e=e):
            pos, rot = _fk(p, q + s * e, t, base)
            return np.concatenate([pos.ravel(), rot.ravel()])

        d = _d4(path, h)
        jac[:, :, k] = d[:12].reshape(4, 3)
        drot = d[12:].reshape(3, 3, 3)
        for b in range(3):
            jw[b, :, k] = _vee(rot0[b].T @ drot[b])
    for i, m in enumerate(_masses(p)):
        mm += m * jac[i].T @ jac[i]
    for b, inertia in enumerate(_tensors(p)):
        mm += jw[b].T @ inertia @ jw[b]
    return mm


# -- random parameters, states and bases --------------------------------------------------------


def _spd_inertia(rng, scale):
    """A random inertia tensor: principal moments from positive second moments (so the triangle
    inequality holds), turned by a random rotation."""
    s = rng.uniform(0.1, 1.0, 3) * scale
    d = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    qm, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return qm @ np.diag(d) @ qm.T


def _random_params(rng, inertia=True, damping=True):
    kw = dict(
        m1=rng.uniform(0.1, 1.0),
        m2=rng.uniform(0.1, 1.0),
        m3=rng.uniform(0.1, 1.0),
        mc=rng.uniform(0.2, 1.5),
        L1a=rng.uniform(0.05, 0.2),
        L1b=rng.uniform(0.05, 0.2),
        L2a=rng.uniform(0.05, 0.2),
        L2b=rng.uniform(0.05, 0.2),
        g=rng.uniform(5.0, 15.0),
        h0=rng.uniform(-1.0, 1.0),
        camera_offset=rng.uniform(-0.1, 0.1, 3),
    )
    if inertia:
        kw.update(
            I2=_spd_inertia(rng, 1e-4), I3=_spd_inertia(rng, 1e-4), Ic=_spd_inertia(rng, 1e-3)
        )
    if damping:
        kw["damping"] = rng.uniform(0.0, 0.05, 3)
    return GimbalParams(**kw)


def _random_base(rng, kind):
    if kind == "fixed":
        return FixedBase(rng.uniform(-1.0, 1.0))
    if kind == "force":
        return ForceDrivenBase(
            force=P.sum_of_sines(
                rng.uniform(-2, 2, 2), rng.uniform(0.2, 3, 2), rng.uniform(0, 6, 2)
            ),
            theta=P.sine(
                rng.uniform(-0.5, 0.5),
                rng.uniform(0.2, 2.0),
                rng.uniform(0, 6),
                offset=rng.uniform(-0.5, 0.5),
            ),
        )
    chans = {}
    for c in ("px", "py", "pz", "roll", "pitch", "yaw"):
        amp = 0.05 if c in ("px", "py", "pz") else 0.4
        chans[c] = P.sine(
            rng.uniform(-amp, amp),
            rng.uniform(0.2, 2.0),
            rng.uniform(0, 6),
            offset=rng.uniform(-amp, amp),
        )
    return PrescribedBase(**chans)


KINDS = ("fixed", "force", "prescribed")


def _state(rng, n):
    return rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.0, 2.0, n)


def _close(a, b, rtol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.max(np.abs(a - b)) <= rtol * (np.max(np.abs(b)) + 1e-300), (a, b)


# -- tests --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_mass_matrix_is_the_symmetric_positive_definite_jacobian_of_the_momenta(kind):
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = _random_params(rng)
        base = _random_base(rng, kind)
        n = base.n_coords
        q, qd = _state(rng, n)
        t = rng.uniform(0, 5)
        m = ref.mass_matrix(p, q, t=t, base=base)
        assert m.shape == (n, n)
        # The momenta are linear in q': their difference quotient is exact up to rounding.
        jac = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 0.5
            hi = ref.momentum(p, q, qd + e, t=t, base=base)
            lo = ref.momentum(p, q, qd - e, t=t, base=base)
            jac[:, j] = hi - lo
        _close(jac, m, 1e-9)
        _close(jac.T, jac, 1e-9)
        assert np.linalg.eigvalsh(m).min() > 0.0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("inertia", [False, True])
def test_mass_matrix_equals_finite_difference_jacobians(kind, inertia):
    rng = np.random.default_rng(2)
    for _ in range(10):
        p = _random_params(rng, inertia=inertia)
        base = _random_base(rng, kind)
        q, _ = _state(rng, base.n_coords)
        t = rng.uniform(0, 5)
        _close(ref.mass_matrix(p, q, t=t, base=base), _mass_matrix_numpy(p, q, t, base), 1e-8)


@pytest.mark.parametrize("kind", KINDS)
def test_energy_equals_finite_difference_kinematics(kind):
    rng = np.random.default_rng(3)
    for _ in range(10):
        p = _random_params(rng)
        base = _random_base(rng, kind)
        q, qd = _state(rng, base.n_coords)
        t = rng.uniform(0, 5)
        big_t, big_v = ref.energy(p, q, qd, t=t, base=base)
        nt, nv = _energy_numpy(p, q, qd, t, base)
        assert abs(big_t - nt) <= 1e-8 * abs(nt)
        assert abs(big_v - nv) <= 1e-12 * (abs(nv) + p.g * p.total_mass * 0.5)


def test_kinematics_positions_velocities_and_body_rates():
    rng = np.random.default_rng(4)
    p = _random_params(rng)
    base = _random_base(rng, "prescribed")
    q, qd = _state(rng, 3)
    t = 0.7
    k = ref.kinematics(p, q, qd, t=t, base=base)
    pos, rot = _fk(p, q, t, base)
    for i, name in enumerate(("p1", "p2", "p3", "pc")):
        _close(k[name], pos[i], 1e-13)
    for i, name in enumerate(("R_A", "R_B", "R_C")):
        _close(k[name], rot[i], 1e-13)
    vel = _d4(lambda s: _fk(p, q + s * qd, t + s, base)[0], 1e-4)
    rdot = _d4(lambda s: _fk(p, q + s * qd, t + s, base)[1], 1e-4)
    for i, name in enumerate(("v1", "v2", "v3", "vc")):
        _close(k[name], vel[i], 1e-8)
    for i, name in enumerate(("w_A", "w_B", "w_C")):
        _close(k[name], _vee(rot[i].T @ rdot[i]), 1e-8)
        # skew(w) = R^T R' must be skew-symmetric: a check of the differences themselves.
        s = rot[i].T @ rdot[i]
        assert np.max(np.abs(s + s.T)) <= 1e-8 * np.max(np.abs(s))


def _lagrange_residual(p, base, q, qd, qdd, t, tq):
    """(M q'' - f, d/dt(dL/dq') - dL/dq - Q, scale): the first from the reference's Hessians,
    the second by finite differences of the reference's L and momenta along a path in time."""
    n = base.n_coords
    eye = np.eye(n)

    def lag(qq, qqd, tt):
        big_t, big_v = ref.energy(p, qq, qqd, t=tt, base=base)
        return big_t - big_v

    def mom(s):
        qs = q + s * qd + 0.5 * s * s * qdd
        return ref.momentum(p, qs, qd + s * qdd, t=t + s, base=base)

    pdot = _d4(mom, 1e-4)
    dldq = np.array([_d4(lambda s, k=k: lag(q + s * eye[k], qd, t), 1e-4) for k in range(n)])
    dldqd = np.array([_d4(lambda s, k=k: lag(q, qd + s * eye[k], t), 1e-3) for k in range(n)])
    _close(ref.momentum(p, q, qd, t=t, base=base), dldqd, 1e-9)
    gen = np.zeros(n)
    gen[:3] = -np.asarray(p.damping) * qd[:3] + np.array([float(x(t)) for x in tq])
    if base.kind == "force":
        gen[3] = float(base.force(t))
    m = ref.mass_matrix(p, q, t=t, base=base)
    f = ref.forcing(p, q, qd, t=t, base=base, torques=tq)
    return m @ qdd - f, pdot - dldq - gen, np.max(np.abs(f)) + np.max(np.abs(m @ qdd))


@pytest.mark.parametrize("kind", KINDS)
def test_forcing_satisfies_lagrange_along_a_path(kind):
    """M q'' - f = d/dt(dL/dq') - dL/dq - Q, with damping, torques and base motion."""
    rng = np.random.default_rng(5)
    for _ in range(10):
        p = _random_params(rng)
        base = _random_base(rng, kind)
        q, qd = _state(rng, base.n_coords)
        qdd = rng.uniform(-5.0, 5.0, base.n_coords)
        tq = [P.sine(rng.uniform(-0.1, 0.1), rng.uniform(0.2, 2.0)) for _ in range(3)]
        lhs, rhs, scale = _lagrange_residual(p, base, q, qd, qdd, rng.uniform(0, 5), tq)
        assert np.max(np.abs(lhs - rhs)) <= 1e-8 * scale, (lhs, rhs)


def _christoffel_forcing(p, base, q, qd):
    eye = np.eye(3)
    dm = np.array(  # dm[j] = dM/dq_j
        [_d4(lambda s, k=k: ref.mass_matrix(p, q + s * eye[k], base=base), 1e-4) for k in range(3)]
    )
    dv = np.array(
        [
            _d4(lambda s, k=k: ref.energy(p, q + s * eye[k], qd, base=base)[1], 1e-4)
            for k in range(3)
        ]
    )
    quad = np.einsum("jki,i,j->k", dm, qd, qd) - 0.5 * np.einsum("kij,i,j->k", dm, qd, qd)
    return -quad - dv - np.asarray(p.damping) * qd


def test_fixed_base_forcing_is_minus_christoffel_terms_and_gravity():
    """Fixed base: f = -sum_ij (dM_ki/dq_j - dM_ij/dq_k / 2) q'_i q'_j - dV/dq - c q', from
    finite differences of the reference's M and V alone."""
    rng = np.random.default_rng(6)
    for _ in range(10):
        p = _random_params(rng)
        base = _random_base(rng, "fixed")
        q, qd = _state(rng, 3)
        _close(ref.forcing(p, q, qd, base=base), _christoffel_forcing(p, base, q, qd), 1e-8)


def test_balanced_point_mass_camera_has_no_inertia_about_psi():
    p = GimbalParams(L2a=GimbalParams().L1a, camera_offset=[0.0, 0.0, GimbalParams().L2b])
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = _state(rng, 3)
        m = ref.mass_matrix(p, q, base=FixedBase(rng.uniform(-1, 1)))
        scale = np.max(np.abs(m))
        assert np.max(np.abs(m[2, :])) <= 1e-14 * scale
        assert np.max(np.abs(m[:, 2])) <= 1e-14 * scale
        assert np.min(np.abs(np.diag(m)[:2])) > 1e-6 * scale
    # An inertia tensor for the camera gives psi its inertia back.
    m = ref.mass_matrix(GimbalParams.balanced(), [0.3, 0.4, 0.5])
    assert m[2, 2] > 1e-3 * np.max(np.abs(m))
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_energy_is_conserved_along_a_reference_trajectory():
    rng = np.random.default_rng(8)
    p = _random_params(rng, damping=False)
    base = FixedBase(0.4)
    y0 = np.array([0.3, 1.0, -0.5, 1.5, -1.0, 2.0])
    sol = solve_ivp(
        ref.rhs(p, base),
        (0.0, 2.0),
        y0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0, 2.0, 41),
    )
    assert sol.success
    e = np.array([sum(ref.energy(p, y[:3], y[3:], base=base)) for y in sol.y.T])
    big_t0 = ref.energy(p, y0[:3], y0[3:], base=base)[0]
    assert np.max(np.abs(e - e[0])) <= 1e-9 * big_t0
    # The motion is not trivial: the kinetic energy changes a lot along the way.
    ts = np.array([ref.energy(p, y[:3], y[3:], base=base)[0] for y in sol.y.T])
    assert np.ptp(ts) > 0.1 * big_t0


def test_damping_dissipates_energy():
    p = GimbalParams(damping=[0.02, 0.02, 0.02], Ic=np.diag([1e-3, 1e-3, 1e-3]))
    base = FixedBase(0.2)
    y0 = np.array([0.3, 1.0, -0.5, 1.5, -1.0, 2.0])
    sol = solve_ivp(
        ref.rhs(p, base),
        (0.0, 1.0),
        y0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        t_eval=np.linspace(0, 1.0, 21),
    )
    e = np.array([sum(ref.energy(p, y[:3], y[3:], base=base)) for y in sol.y.T])
    assert np.all(np.diff(e) < 0.0)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="q"):
        ref.mass_matrix(GimbalParams(), [0.0, 0.0])
    with pytest.raises(ValueError, match="torques"):
        ref.forcing(GimbalParams(), [0.0] * 3, [0.0] * 3, torques=[0.0, 1.0])
    with pytest.raises(ValueError, match="x"):
        ref.mass_matrix(GimbalParams(), [0.0] * 3, base=ForceDrivenBase())


def test_report_hand_velocity_of_motor_3_misses_the_parent_rotation():
    """docs/MODEL.md: the report's v_m3 = v_m2 + R_B [0, L2b phi', 0] leaves out frame A's rotation.
    It agrees with the reference's total derivative when rho' = 0 and not otherwise."""
    p = GimbalParams()
    q = np.array([0.4, 0.7, -0.3])

    def report_v3(qd):
        k = ref.kinematics(p, q, qd)
        v2 = k["R_A"] @ np.array([0.0, p.L1a * qd[0], 0.0])
        _close(v2, k["v2"], 1e-13)  # the report's v_m2 is right on a fixed base
        return v2 + k["R_B"] @ np.array([0.0, p.L2b * qd[1], 0.0]), k["v3"]

    a, b = report_v3(np.array([0.0, 1.3, 0.5]))
    _close(a, b, 1e-13)
    a, b = report_v3(np.array([1.0, 1.3, 0.5]))
    assert np.linalg.norm(a - b) > 0.05 * np.linalg.norm(b)
