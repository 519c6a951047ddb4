"""End-to-end checks of the public API: results, solver behaviour against scipy, errors, GIL."""

from __future__ import annotations

import importlib
import inspect
import sys
import threading

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gimbal_rs as g
from gimbal_rs import profiles

Q0 = [0.3, 0.5, 0.2]
QD0 = [0.0, 0.0, 0.0]


def numpy_rhs(params, base=None):
    """scipy-style rhs through the fast path's M and f (to compare the integrators alone)."""

    def f(t, y):
        n = y.size // 2
        q, qd = y[:n], y[n:]
        m = g.mass_matrix(params, q, t=t, base=base)
        return np.concatenate([qd, np.linalg.solve(m, g.forcing(params, q, qd, t=t, base=base))])

    return f


def test_result_shapes_and_scipy_layout():
    r = g.simulate(g.GimbalParams(), Q0, QD0, (0.0, 1.0), t_eval=np.linspace(0, 1, 11))
    assert r.success and r.status == 0
    assert r.t.shape == (11,) and r.q.shape == (11, 3) and r.y.shape == (6, 11)
    np.testing.assert_array_equal(r.y[:3].T, r.q)
    np.testing.assert_array_equal(r.y[3:].T, r.qd)
    for name in ("p1", "p2", "p3", "pc", "d", "F_cam", "F_C", "F_A1", "F_A2"):
        assert getattr(r, name).shape == (11, 3), name
    assert r.R_C.shape == (11, 3, 3)
    np.testing.assert_allclose(np.linalg.norm(r.d, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(r.lock_index, np.abs(np.sin(r.q[:, 1])))
    assert r.coordinates == ("rho", "phi", "psi")
    np.testing.assert_allclose(r.q[0], Q0)


def test_geometry_of_the_default_pose():
    p = g.GimbalParams()
    r = g.simulate(p, [0.0, 0.0, 0.0], QD0, (0.0, 0.0), t_eval=[0.0])
    np.testing.assert_allclose(r.p1[0], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(r.p2[0], [p.L1a, 0, p.L1b], atol=1e-15)
    np.testing.assert_allclose(r.p3[0], [p.L1a - p.L2a, 0, p.L1b - p.L2b], atol=1e-15)
    np.testing.assert_allclose(r.pc[0], r.p3[0] + [p.Lcam / 3, 0, p.Hcam / 2], atol=1e-15)
    np.testing.assert_allclose(r.d[0], [1, 0, 0])
    heights = p.m2 * r.p2[0, 2] + p.m3 * r.p3[0, 2] + p.mc * r.pc[0, 2]
    np.testing.assert_allclose(r.V[0], p.g * heights)
    assert r.T[0] == 0.0


def test_step_counts_equal_scipy_rk45_and_accuracy_no_worse():
    p = g.GimbalParams()
    y0 = np.array(Q0 + QD0)
    ours = g.simulate(p, Q0, QD0, (0.0, 5.0), rtol=1e-6, atol=1e-9)
    sp = solve_ivp(numpy_rhs(p), (0.0, 5.0), y0, method="RK45", rtol=1e-6, atol=1e-9)
    assert abs(ours.n_accepted - (sp.t.size - 1)) <= 0.03 * sp.t.size
    assert abs(ours.nfev - sp.nfev) <= 0.03 * sp.nfev
    # Accuracy against a tight DOP853 over a horizon where the motion is still predictable.
    t1 = 1.0
    ref = solve_ivp(numpy_rhs(p), (0, t1), y0, method="DOP853", rtol=1e-12, atol=1e-12)
    a = g.simulate(p, Q0, QD0, (0, t1), t_eval=[t1])
    b = solve_ivp(numpy_rhs(p), (0, t1), y0, method="RK45", rtol=1e-6, atol=1e-9, t_eval=[t1])
    err_ours = np.abs(a.y[:, -1] - ref.y[:, -1]).max()
    err_scipy = np.abs(b.y[:, -1] - ref.y[:, -1]).max()
    assert err_ours <= 1.5 * err_scipy + 1e-12


def test_t_eval_uses_dense_output_and_does_not_change_steps():
    p = g.GimbalParams()
    free = g.simulate(p, Q0, QD0, (0.0, 2.0))
    te = np.linspace(0.0, 2.0, 1001)
    dense = g.simulate(p, Q0, QD0, (0.0, 2.0), t_eval=te)
    assert (free.n_accepted, free.n_rejected, free.nfev) == (
        dense.n_accepted, dense.n_rejected, dense.nfev)  # fmt: skip
    np.testing.assert_array_equal(dense.t, te)
    np.testing.assert_allclose(dense.q[-1], free.q[-1], rtol=1e-12)
    sp = solve_ivp(numpy_rhs(p), (0, 2.0), Q0 + QD0, method="RK45", rtol=1e-6, atol=1e-9,
                   t_eval=te)  # fmt: skip
    np.testing.assert_allclose(dense.y, sp.y, rtol=1e-6, atol=1e-6)


def test_backward_integration_returns_to_the_start():
    p = g.GimbalParams.balanced()
    fwd = g.simulate(p, Q0, [1.0, -0.5, 2.0], (0.0, 2.0), rtol=1e-11, atol=1e-12)
    back = g.simulate(p, fwd.q[-1], fwd.qd[-1], (2.0, 0.0), rtol=1e-11, atol=1e-12,
                      t_eval=[2.0, 1.0, 0.0])  # fmt: skip
    assert back.success and np.all(np.diff(back.t) < 0)
    np.testing.assert_allclose(back.q[-1], Q0, atol=1e-7)


def test_constant_torque_against_damping_reaches_its_terminal_rate():
    # Motor 1's axis is vertical on an untilted base: gravity does no work on rho, so a constant
    # torque tau against damping c spins the whole gimbal up to rho' = tau / c.
    p = g.GimbalParams.balanced(damping=(0.05, 0.05, 0.05))
    r = g.simulate(p, Q0, QD0, (0.0, 60.0), torques=(0.01, 0.0, 0.0), t_eval=[60.0])
    assert r.qd[-1, 0] == pytest.approx(0.01 / 0.05, rel=1e-4)


def test_force_driven_with_prescribed_tilt_runs():
    base = g.ForceDrivenBase(force=profiles.step(0.5, 2.0), theta=profiles.sine(0.2, 1.0))
    r = g.simulate(g.GimbalParams(), Q0 + [0.0], QD0 + [0.0], (0.0, 2.0), base=base)
    assert r.success and r.q.shape[1] == 4 and r.coordinates[-1] == "x"
    assert r.q[-1, 3] > 0.0  # pushed along +i
    np.testing.assert_allclose(r.R_H[-1], base.pose([2.0])[1][0], atol=1e-14)


def test_prescribed_base_with_constant_channels_equals_fixed_base():
    p = g.GimbalParams()
    a = g.simulate(p, Q0, QD0, (0, 1), base=g.FixedBase(theta=0.3), t_eval=[1.0])
    b = g.simulate(p, Q0, QD0, (0, 1), base=g.PrescribedBase(pitch=0.3), t_eval=[1.0])
    np.testing.assert_allclose(a.y, b.y, rtol=1e-12, atol=1e-12)
    assert a.nfev == b.nfev


def _closed_form(t):
    """Value, rate, acceleration of each profile below, written out by hand (independent of
    the core, which evaluates every profile)."""
    w1, w2, w3 = 2 * np.pi * 1.7, 2 * np.pi * 2.0, 2 * np.pi * 7.0
    s = np.clip((t - 0.2) / 0.9, 0.0, 1.0)
    inside = (t > 0.2) & (t < 1.1)
    return [
        (0.4 + 0 * t, 0 * t, 0 * t),
        (0.1 + 0.3 * np.sin(w1 * t + 0.4), 0.3 * w1 * np.cos(w1 * t + 0.4),
         -0.3 * w1**2 * np.sin(w1 * t + 0.4)),
        (0.2 + 0.1 * np.sin(w2 * t + 0.3) + 0.05 * np.sin(w3 * t + 1.0),
         0.1 * w2 * np.cos(w2 * t + 0.3) + 0.05 * w3 * np.cos(w3 * t + 1.0),
         -0.1 * w2**2 * np.sin(w2 * t + 0.3) - 0.05 * w3**2 * np.sin(w3 * t + 1.0)),
        (-1.0 + 3.0 * s**3 * (10 - 15 * s + 6 * s * s),
         np.where(inside, 3.0 * 30 * s * s * (1 - s) ** 2 / 0.9, 0.0),
         np.where(inside, 3.0 * 60 * s * (1 - s) * (1 - 2 * s) / 0.81, 0.0)),
        (np.where(t >= 0.5, 2.0, -1.0), 0 * t, 0 * t),
        (np.where((t >= 0.3) & (t < 0.7), 3.0, 0.0), 0 * t, 0 * t),
        (0.3 - t + 0.5 * t**2 + 0.25 * t**3, -1 + t + 0.75 * t**2, 1 + 1.5 * t),
        (2 * np.sin(np.pi * t) - 1, 2 * np.pi * np.cos(np.pi * t),
         -2 * np.pi**2 * np.sin(np.pi * t)),
    ]  # fmt: skip


PROFILES = [
    profiles.constant(0.4),
    profiles.sine(0.3, 1.7, 0.4, 0.1),
    profiles.sum_of_sines([0.1, 0.05], [2.0, 7.0], [0.3, 1.0], offset=0.2),
    profiles.smooth_step(0.2, 1.1, -1.0, 2.0),
    profiles.step(0.5, 2.0, v0=-1.0),
    profiles.pulse(0.3, 0.4, 3.0),
    profiles.polynomial(0.3, -1.0, 0.5, 0.25),
    2.0 * profiles.sine(1.0, 0.5) - profiles.constant(1.0),
]


@pytest.mark.parametrize("k", range(len(PROFILES)))
def test_profiles_match_their_closed_forms(k):
    t = np.linspace(-0.5, 2.5, 301)
    got = np.vstack(PROFILES[k].derivatives(t))
    np.testing.assert_allclose(got, np.vstack(_closed_form(t)[k]), rtol=1e-9, atol=1e-9)
    assert np.shape(PROFILES[k](0.25)) == ()
    assert PROFILES[k].derivatives(t[:300].reshape(6, 50))[0].shape == (6, 50)


def test_spline_profile_matches_scipy_natural_spline():
    interpolate = pytest.importorskip("scipy.interpolate")
    tk, yk = [0.0, 0.3, 0.7, 1.2, 2.0], [0.0, 1.0, -0.5, 0.2, 0.1]
    cs = interpolate.CubicSpline(tk, yk, bc_type="natural")
    t = np.linspace(0.0, 2.0, 201)
    got = np.vstack(profiles.spline(tk, yk).derivatives(t))
    np.testing.assert_allclose(got, np.vstack([cs(t), cs(t, 1), cs(t, 2)]), rtol=1e-9, atol=1e-9)
    # Beyond the table: the end tangent, no curvature.
    v, d1, d2 = profiles.spline(tk, yk).derivatives(np.array([-1.0, 3.0]))
    np.testing.assert_allclose(v, [cs(0.0) - cs(0.0, 1), cs(2.0) + cs(2.0, 1)], rtol=1e-12)
    np.testing.assert_allclose(d1, [cs(0.0, 1), cs(2.0, 1)], rtol=1e-12)
    assert np.all(d2 == 0.0)


def test_balanced_point_mass_camera_is_refused_with_the_coordinate_and_fix():
    p = g.GimbalParams(L2a=0.12, camera_offset=[0.0, 0.0, 0.10])
    with pytest.raises(g.SingularMassMatrixError) as ei:
        g.simulate(p, Q0, QD0, (0.0, 1.0))
    assert ei.value.coordinate == "psi" and ei.value.t == 0.0
    assert "Ic" in str(ei.value) and "camera_offset" in str(ei.value)
    assert g.simulate(g.GimbalParams.balanced(), Q0, QD0, (0.0, 1.0)).success


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: g.simulate(g.GimbalParams(), [np.nan, 0, 0], QD0, (0, 1)), r"q0\[0\] \(rho\)"),
        (lambda: g.simulate(g.GimbalParams(), [0, 0], QD0, (0, 1)), "3 coordinates"),
        (
            lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), base=g.ForceDrivenBase()),
            "4 coordinates",
        ),
        (lambda: g.GimbalParams(m2=-1.0), "m2"),
        (lambda: g.GimbalParams(mc=0.0), "mc"),
        (lambda: g.GimbalParams(Ic=np.diag([1.0, 1.0, 3.0])), "triangle"),
        (lambda: g.GimbalParams(I2=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"),
        (lambda: g.GimbalParams(damping=(0, -1, 0)), "damping"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), rtol=0.0), "rtol"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), rtol=-1e-3), "rtol"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), t_eval=[0.5, 2.0]), "t_span"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), t_eval=[0.5, 0.2]), "sorted"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, 1), atol=[1e-9, 1e-9]), "atol"),
        (lambda: profiles.spline([0.0, 2.0, 1.0], [0.0, 1.0, 2.0]), "strictly increasing"),
        (lambda: g.PrescribedBase(px=profiles.step(0.1)), "twice differentiable"),
        (lambda: g.simulate(g.GimbalParams(), Q0, QD0, (0, float("inf"))), "finite"),
    ],
)
def test_bad_input_raises_a_typed_error_with_a_useful_message(call, match):
    with pytest.raises(g.InvalidParameterError, match=match) as ei:
        call()
    assert isinstance(ei.value, ValueError) and isinstance(ei.value, g.GimbalError)


def test_failed_integration_reports_status_like_scipy():
    r = g.simulate(g.GimbalParams(), Q0, QD0, (0.0, 5.0), max_steps=10)
    assert r.status == -1 and not r.success and "max_steps" in r.message
    assert r.t_failed is not None and r.t[-1] == pytest.approx(r.t_failed)


def test_simulate_releases_the_gil_while_the_core_runs() -> None:
    """A second thread sees the first one inside the core call (its innermost Python frame
    at the core call of ``Model.simulate``, which ``simulate`` runs), twice, with time to run in
    between: impossible if the call held the GIL. No timing is asserted; the run only has to
    outlast a few thread switches."""
    sim = importlib.import_module("gimbal_rs.simulate")  # the module, not the function

    run = sim.Model.simulate
    src, first = inspect.getsourcelines(run)
    line = first + next(i for i, s in enumerate(src) if "self._h.simulate(" in s)
    inside = threading.Event()
    seen = 0
    runner_id: list[int] = []

    def watch() -> None:
        nonlocal seen
        while not inside.is_set() and runner.is_alive():
            frame = sys._current_frames().get(runner_id[0]) if runner_id else None
            if frame is not None and frame.f_code is run.__code__ \
                    and frame.f_lineno == line:  # fmt: skip
                seen += 1
                if seen >= 2:
                    inside.set()
            threading.Event().wait(0.001)

    def work() -> None:
        runner_id.append(threading.get_ident())
        ready.wait()
        g.simulate(g.GimbalParams.balanced(damping=(0.001,) * 3), [0, 0.3, 0], [3.0, 2.0, 5.0],
                   (0.0, 2000.0), rtol=1e-10, atol=1e-12, t_eval=[2000.0],
                   max_steps=100_000_000)  # fmt: skip

    ready = threading.Event()
    runner = threading.Thread(target=work)
    runner.start()
    watcher = threading.Thread(target=watch)
    ready.set()
    watcher.start()
    watcher.join()
    runner.join()
    assert inside.is_set(), f"seen inside the core {seen} times"


def test_velocities_accelerations_and_rates_are_the_time_derivatives():
    base = g.PrescribedBase(px=profiles.sine(0.02, 1.5), yaw=profiles.sine(0.2, 0.7),
                            roll=profiles.sine(0.1, 1.1, 0.3))  # fmt: skip
    p = g.GimbalParams.balanced(camera_offset=[0.02, 0.01, 0.09])
    h = 1e-5
    te = np.array([0.5 - h, 0.5, 0.5 + h])
    r = g.simulate(p, Q0, [1.0, -0.5, 2.0], (0.0, 1.0), base=base, t_eval=te,
                   rtol=1e-12, atol=1e-13)  # fmt: skip
    for pos, vel, acc in (("p2", "v2", "a2"), ("p3", "v3", "a3"), ("pc", "vc", "ac")):
        x, v, a = getattr(r, pos), getattr(r, vel), getattr(r, acc)
        np.testing.assert_allclose((x[2] - x[0]) / (2 * h), v[1], atol=1e-7)
        np.testing.assert_allclose((v[2] - v[0]) / (2 * h), a[1], atol=1e-5)
    rdot = (r.R_C[2] - r.R_C[0]) / (2 * h)
    skew = rdot @ r.R_C[1].T
    np.testing.assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], r.w_C[1], atol=1e-7)
    fc = p.mc * (r.ac[1] + [0.0, 0.0, p.g])
    np.testing.assert_allclose(r.R_C[1].T @ fc, r.F_cam[1], rtol=1e-12)


def test_ctrl_c_interrupts_a_long_simulate(ctrl_c_during):
    """SIGINT during a run (GIL released) stops it and raises KeyboardInterrupt promptly."""
    with pytest.raises(KeyboardInterrupt), ctrl_c_during():
        # Without the interrupt this runs for max_steps (several seconds), then returns.
        g.simulate(g.GimbalParams.balanced(), Q0, [3.0, 2.0, 5.0], (0.0, 1e7),
                   rtol=1e-12, atol=1e-13, t_eval=[1e7], max_steps=20_000_000)  # fmt: skip


def test_first_step_longer_than_the_span_is_refused_and_a_valid_one_is_used():
    with pytest.raises(g.InvalidParameterError, match="first_step"):
        g.simulate(g.GimbalParams(), Q0, QD0, (0.0, 1.0), first_step=5.0)
    a = g.simulate(g.GimbalParams(), Q0, QD0, (0.0, 1.0), first_step=1e-4)
    b = g.simulate(g.GimbalParams(), Q0, QD0, (0.0, 1.0))
    assert a.success and a.t[1] == pytest.approx(1e-4) and b.t[1] != pytest.approx(1e-4)
