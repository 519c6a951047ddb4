"""The designer (gimbal_rs.designer): inverse dynamics against the sympy reference in every base
mode and through simulate (round trip), inverse kinematics against plain numpy, the exact
linearisation's frequencies against the period of small free swings, the issue's quoted numbers
recomputed from the model, and typed errors for bad input."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import designer as D
from gimbal_rs import profiles as P
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.summary import oscillation


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _zxz(q) -> np.ndarray:
    return _rz(q[0]) @ _rx(q[1]) @ _rz(q[2])


def _hand() -> g.PrescribedBase:
    """The shipped handheld scenario's hand shake (python/gimbal_rs/scenarios/handheld.toml)."""
    from gimbal_rs import scenario

    return scenario.load("handheld").variants[0].base  # type: ignore[return-value]


def _params() -> g.GimbalParams:
    return g.GimbalParams.balanced(camera_offset=[0.02, 0.01, 0.08], damping=[0.02, 0.03, 0.01])


_BASES = [
    g.FixedBase(0.2),
    g.ForceDrivenBase(force=P.sine(1.5, 2.0, offset=0.3), theta=P.sine(0.1, 0.5, 0.2)),
    g.PrescribedBase(
        px=P.sine(0.004, 1.1), py=P.sine(0.003, 0.9, 0.7), pz=P.sine(0.005, 0.7, 1.9),
        roll=P.sine(0.05, 1.3, 0.3), pitch=P.sine(0.07, 0.8, 2.4), yaw=P.sine(0.09, 0.6, 1.0),
    ),
]  # fmt: skip


# -- inverse dynamics ---------------------------------------------------------------------------
@pytest.mark.parametrize("base", _BASES, ids=lambda b: b.kind)
def test_inverse_dynamics_matches_the_sympy_reference(base: g.Base) -> None:
    pytest.importorskip("sympy")
    from gimbal_rs import reference as ref

    rng = np.random.default_rng(14)
    p = _params()
    k = base.n_coords
    n = 6
    t = rng.uniform(0.0, 3.0, n)
    q = rng.uniform(-2.0, 2.0, (n, k))
    qd = rng.uniform(-3.0, 3.0, (n, k))
    qdd = rng.uniform(-5.0, 5.0, (n, k))
    res = D.inverse_dynamics(p, q, qd, qdd, t=t, base=base)
    for i in range(n):
        m = ref.mass_matrix(p, q[i], t=t[i], base=base)
        f = ref.forcing(p, q[i], qd[i], t=t[i], base=base)
        want = m @ qdd[i] - f
        if k == 4:  # the reference's f holds the base's own force; inverse dynamics does not
            want[3] += float(base.force(t[i]))  # type: ignore[attr-defined]
        np.testing.assert_allclose(res.tau[i], want, rtol=1e-10, atol=1e-10)
    one = D.inverse_dynamics(p, q[0], qd[0], qdd[0], t=t[0], base=base)
    np.testing.assert_array_equal(one.tau, res.tau[0])
    assert res.F_cam.shape == (n, 3) and res.lock_index.shape == (n,)


def _motion(t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth joint motion with exact rates and accelerations."""
    amp = np.array([0.6, 0.4, 0.8, 0.05])[:k]
    w = np.array([2.1, 3.3, 1.7, 2.6])[:k]
    off = np.array([0.2, 0.7, -0.3, 0.0])[:k]
    ph = np.array([0.3, 1.1, 0.0, 0.5])[:k]
    arg = np.outer(t, w) + ph
    return off + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)


@pytest.mark.parametrize("base", _BASES, ids=lambda b: b.kind)
def test_simulate_driven_by_the_inverse_dynamics_reproduces_the_motion(base: g.Base) -> None:
    p = _params()
    k = base.n_coords
    t = np.linspace(0.0, 2.0, 2001)
    q, qd, qdd = _motion(t, k)
    tau = D.inverse_dynamics(p, q, qd, qdd, t=t, base=base).tau
    torques = [P.spline(t, tau[:, i]) for i in range(3)]
    if isinstance(base, g.ForceDrivenBase):
        base = g.ForceDrivenBase(force=P.spline(t, tau[:, 3]), theta=base.theta)
    r = g.simulate(p, q[0], qd[0], (t[0], t[-1]), base=base, t_eval=t, torques=torques,
                   rtol=1e-10, atol=1e-12)  # fmt: skip
    assert r.success, r.message
    # The torques are splines through samples 1 ms apart: the motion follows to ~1e-6 rad.
    assert np.max(np.abs(r.q - q)) < 2e-5, np.max(np.abs(r.q - q))


# -- inverse kinematics -------------------------------------------------------------------------
def test_camera_angles_give_the_orientation_on_both_branches_and_stay_continuous() -> None:
    base = _BASES[2]
    t = np.linspace(0.0, 3.0, 301)
    q_true = np.stack([0.3 + 2.0 * t, 0.9 - 0.55 * t, -1.0 + 3.0 * t], axis=1)  # through phi = 0
    r_h = base.pose(t)[1]
    r_c = r_h @ np.array([_zxz(qi) for qi in q_true])
    a = D.camera_angles(r_c, base, t=t, near=q_true[0])
    for i in range(t.size):
        np.testing.assert_allclose(r_h[i] @ _zxz(a.q[i]), r_c[i], atol=1e-12)
        np.testing.assert_allclose(r_h[i] @ _zxz(a.alternate[i]), r_c[i], atol=1e-12)
    np.testing.assert_allclose(a.q, q_true, atol=1e-8)
    np.testing.assert_allclose(a.lock_index, np.abs(np.sin(q_true[:, 1])), atol=1e-12)
    b = D.camera_angles(r_c[5], r_h[5], branch=-1)
    assert math.sin(b.q[1]) < 0 and a.q[5][1] > 0


def test_an_upright_level_camera_is_gimbal_lock() -> None:
    a = D.camera_angles(np.eye(3))
    assert a.flagged and a.lock_index == 0.0 and a.q[1] == 0.0
    with pytest.raises(InvalidParameterError, match="gimbal lock"):
        D.camera_angles(np.eye(3), at_lock="raise")
    # Level and looking at the horizon, anywhere: the same.
    level = D.pointing_angles([1.0, 0.3, 0.0], strategy="level")
    assert level.flagged and level.lock_index < 1e-12
    # And it cannot pitch the lens either: the pointing index is zero there.
    assert D.pointing_index([0.0, 0.0, 0.0]) < 1e-12


@pytest.mark.parametrize("strategy", D.STRATEGIES)
def test_pointing_angles_point_the_lens(strategy: str) -> None:
    base = _BASES[2]
    t = np.linspace(0.0, 2.0, 101)
    d = np.stack([np.cos(t), 0.5 * np.sin(t), 0.4 + 0.3 * t], axis=1)
    a = D.pointing_angles(d, base, strategy=strategy, rho=0.3, azimuth=0.7, t=t)
    r_h = base.pose(t)[1]
    lens = (r_h @ np.array([_zxz(x) for x in a.q]))[:, :, 0]
    np.testing.assert_allclose(lens, d / np.linalg.norm(d, axis=1)[:, None], atol=1e-12)
    assert np.all(np.abs(np.diff(a.q, axis=0)) < 0.2)  # continuous
    if strategy == "hold-rho":
        assert np.all(a.q[:, 0] == 0.3)
    if strategy == "level":
        y_c = (r_h @ np.array([_zxz(x) for x in a.q]))[:, :, 1]
        assert np.max(np.abs(y_c[:, 2])) < 1e-12
    if strategy == "track-aligned":
        assert np.all(a.q[:, 0] == a.q[0, 0])
        x_a = (r_h[0] @ _rz(a.q[0, 0]))[:, 0]
        assert abs(math.atan2(x_a[1], x_a[0]) - 0.7) < 1e-12


def test_pointing_straight_up_is_a_keyhole_only_for_a_gimbal_holding_phi() -> None:
    up = D.pointing_angles([0.0, 0.0, 1.0], strategy="track-aligned", azimuth=0.0)
    assert abs(up.q[1] - math.pi / 2) < 1e-12  # far from orientation lock
    assert up.lock_index == pytest.approx(1.0)
    assert up.pointing_index == pytest.approx(1.0)
    assert D.pointing_index(up.q, joints=(True, False, True)) < 1e-12


# -- holding ------------------------------------------------------------------------------------
def test_holding_keeps_the_camera_still_and_simulate_agrees() -> None:
    p = g.GimbalParams.balanced(damping=[0.01, 0.01, 0.01])
    base = _hand()
    target = D.camera_orientation(0.3, math.radians(20.0), math.radians(10.0))
    t = np.linspace(0.0, 2.0, 2001)
    h = D.holding(p, base, target, t)
    assert h.exact
    r_h = base.pose(t)[1]
    r_c = r_h @ np.array([_zxz(x) for x in h.q])
    assert np.max(np.abs(r_c - target)) < 1e-12
    torques = [P.spline(t, h.tau[:, i]) for i in range(3)]
    r = g.simulate(p, h.q[0], h.qd[0], (0.0, 2.0), base=base, t_eval=t, torques=torques,
                   rtol=1e-10, atol=1e-12)  # fmt: skip
    assert r.success
    drift = np.max(np.abs(r.R_C - target))
    assert drift < 1e-4, drift
    np.testing.assert_allclose(h.power, h.tau * h.qd)
    assert h.peak_torque.shape == (3,) and h.min_lock_index > 0


def test_holding_five_degrees_from_lock_under_the_hand_shake() -> None:
    """The issue's figure (about 4.4 N m and 1,500 deg/s of motor 1), recomputed: the camera
    held still, level in heading and elevation, rolled 5 deg off the upright (phi = 5 deg),
    under the handheld scenario's hand shake. Near lock, motor 1 and motor 3 fight each other:
    their rates go as the hand's rate over |sin phi|, and |sin phi| drops to ~0.02 when the
    hand's own roll brings the camera within about a degree of lock."""
    base = _hand()
    t = np.linspace(0.0, 5.0, 5001)
    target = D.camera_orientation(0.0, 0.0, math.radians(5.0))
    for p in (g.GimbalParams.balanced(damping=[0.01] * 3),
              g.GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10])):  # fmt: skip
        h = D.holding(p, base, target, t)
        rate1 = math.degrees(h.peak_rate[0])
        assert 1300 < rate1 < 1700, rate1
        assert 3.8 < h.peak_torque[0] < 5.0, h.peak_torque
        # Motor 1 and motor 3 turn nearly opposite each other (their axes almost coincide).
        assert math.degrees(h.peak_rate[2]) > 0.9 * rate1
        assert h.min_lock_index < 0.03


def test_a_target_at_lock_or_out_of_reach_is_refused() -> None:
    p = g.GimbalParams.balanced()
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(InvalidParameterError, match="gimbal lock"):
        D.holding(p, g.FixedBase(), np.eye(3), t)
    with pytest.raises(InvalidParameterError, match="level horizon"):
        D.holding(p, _hand(), [0.0, 0.0, 1.0], t, strategy="level")
    with pytest.raises(InvalidParameterError, match="orthonormal"):
        D.camera_angles(np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    with pytest.raises(InvalidParameterError, match="reflection"):
        D.camera_angles(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InvalidParameterError, match="non-zero length"):
        D.pointing_angles([0.0, 0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="strategy"):
        D.pointing_angles([1.0, 0.0, 0.0], strategy="keep-calm")
    with pytest.raises(InvalidParameterError, match="force-driven"):
        D.holding(p, g.ForceDrivenBase(), np.tile([1.0, 0.0, -0.5], (t.size, 1)), t)
    # The lens along arm 1 (x_A) with rho held: phi does not move it, the keyhole.
    with pytest.raises(InvalidParameterError, match="keyhole"):
        D.holding(p, g.FixedBase(), [1.0, 0.0, 0.0], t, strategy="hold-rho", rho=0.0)
    with pytest.raises(InvalidParameterError, match="keyhole"):
        D.holding(p, g.FixedBase(), np.tile([1.0, 0.0, 0.0], (t.size, 1)), t, strategy="hold-rho")
    assert D.pointing_angles([1.0, 0.0, 0.0], strategy="hold-rho").flagged
    with pytest.raises(InvalidParameterError, match="shape"):
        D.inverse_dynamics(p, [0.0, 0.0], [0.0] * 3, [0.0] * 3)


# -- statics ------------------------------------------------------------------------------------
def test_the_balanced_camera_still_needs_a_static_phi_hold_from_motor_3s_weight() -> None:
    """Motor 3 hangs L2b = 10 cm below motor 2's axis: with the camera's roll at 90 deg (phi =
    90 deg) its weight needs m3 g L2b on phi, balanced camera or not."""
    p = g.GimbalParams.balanced()
    m = D.holding_torque_map(p, np.radians([-30.0, 0.0, 30.0]), np.radians(np.arange(-90, 91, 15)))
    assert m.peak[1] == pytest.approx(p.m3 * p.g * p.L2b, rel=1e-12)
    assert m.peak[1] == pytest.approx(0.245, abs=0.001)
    assert m.peak[0] < 1e-12  # a level handle: gravity never turns rho
    # The map's torques are the static inverse dynamics: -f(q, 0).
    i, j = 2, 3
    np.testing.assert_allclose(m.tau[i, j], -g.forcing(p, m.q[i, j], np.zeros(3)), atol=1e-14)
    assert m.flagged[1, 6] and not m.flagged[0, 0]


# -- linearisation and modes --------------------------------------------------------------------
@pytest.mark.parametrize(
    "offset", [[0.0, 0.0, 0.10], [0.015, 0.0, 0.10]], ids=["balanced", "nose-heavy"]
)
def test_natural_frequencies_match_small_free_swings(offset: list[float]) -> None:
    p = g.GimbalParams.balanced(camera_offset=offset)
    modes = D.natural_frequencies(p, guess=(0.0, 0.1, -1.0))
    assert modes.frequency.size >= 1 and np.all(np.abs(modes.damping_ratio) < 1e-9)
    if p.is_balanced:  # the pendulum of motor 3 about motor 2's axis alone
        assert modes.dominant == ("phi",) and modes.neutral == 4
    for f, shape in zip(modes.frequency, modes.shape, strict=True):
        amp = 1e-4
        q0 = modes.q + amp * shape
        period = 1.0 / f
        t = np.linspace(0.0, 6 * period, 6001)
        r = g.simulate(p, q0, np.zeros(3), (0.0, t[-1]), t_eval=t, rtol=1e-11, atol=1e-14)
        i = int(np.argmax(np.abs(shape)))
        osc = oscillation(r.t, r.q[:, i])
        assert osc.period == pytest.approx(period, rel=2e-4), (osc.period, period)


def test_linearize_is_the_derivative_of_the_forward_dynamics() -> None:
    """Against complex-free central differences of q'' = M^-1 (f + tau) from mass_matrix and
    forcing (the Rust tests check every base mode; here the Python boundary)."""
    p = _params()
    base = _BASES[2]
    q, qd, t = np.array([0.3, 0.8, -0.5]), np.array([0.4, -0.3, 0.7]), 0.37
    a, b = D.linearize(p, q, qd, base=base, t=t)
    assert a.shape == (6, 6) and b.shape == (6, 3)

    def qdd(x: np.ndarray) -> np.ndarray:
        m = g.mass_matrix(p, x[:3], t=t, base=base)
        f = g.forcing(p, x[:3], x[3:6], t=t, base=base, torques=list(x[6:]))
        return np.linalg.solve(m, f)

    x0 = np.concatenate([q, qd, np.zeros(3)])
    h = 1e-6
    jac = np.array([(qdd(x0 + h * e) - qdd(x0 - h * e)) / (2 * h) for e in np.eye(9)]).T
    np.testing.assert_allclose(a[3:], jac[:, :6], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b[3:], jac[:, 6:], rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(a[:3], np.hstack([np.zeros((3, 3)), np.eye(3)]))


# -- the shipped sizing study -------------------------------------------------------------------
def test_the_sizing_study_shakes_the_hand_of_the_handheld_scenario() -> None:
    from gimbal_rs import scenario

    sizing = scenario.load("sizing")
    assert [v.base.spec() for v in sizing.variants] == [_hand().spec()] * 2
    a, b = (v.params for v in sizing.variants)
    # Only the balance differs.
    assert a.is_balanced and not b.is_balanced
    assert a.replace(camera_offset=b.camera_offset) == b
    again = scenario.loads(scenario.to_toml(sizing.resolved()), source="resolved.toml")
    assert again.designer == sizing.designer


def test_the_sizing_study_writes_its_figures_numbers_and_data(tmp_path) -> None:
    from gimbal_rs import scenario

    sc = scenario.load("sizing").with_horizon(0.5)
    scenario.run_study([sc], tmp_path / "out", animate=False, progress=None)
    d = tmp_path / "out" / "sizing"
    for f in ("holding_map.png", "holding.png", "indices.png", "modes.png"):
        assert (d / f).stat().st_size > 10_000, f
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "## The designer's questions" in text
    assert "| balanced | 0 | 0.245 |" in text  # the static phi hold of motor 3's weight
    with np.load(d / "data" / "unbalanced.designer.npz") as z:
        assert z["map_tau"].shape == (25, 37, 3)
        assert z["hold0_tau"].shape == (5001, 3)
        assert np.all(z["modes_frequency"] > 0)


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ("[designer]\n", "asks for nothing"),
        ("[designer]\nmodez = true\n", "did you mean 'modes'"),
        ("[designer]\n[[designer.hold]]\nroll = 5.0\n", "designer.hold[0].label"),
        ("[designer]\n[[designer.hold]]\nlabel = 'x'\ndirection = [0, 0, 0]\n", "non-zero length"),
        (
            "[designer]\n[[designer.hold]]\nlabel = 'x'\ndirection = [1, 0, 0]\nroll = 1\n",
            "not both",
        ),
        ("[designer]\n[[designer.hold]]\nlabel = 'x'\nstrategy = 'level'\n", "direction target"),
        ("[designer.holding_map]\nelevation = [0.5, -0.5]\n", "high > low"),
    ],
)
def test_bad_designer_tables_name_the_key(table: str, needle: str) -> None:
    from gimbal_rs import scenario

    text = 'name = "d"\n[time]\nt_end = 0.1\nn_out = 3\n' + table
    with pytest.raises(scenario.ScenarioError, match=re.escape(needle)):
        scenario.loads(text)


def test_tracking_an_overhead_pass_with_rho_turned_to_the_track() -> None:
    """A plane 300 m up at 70 m/s passing 10 m to the side: with rho turned once to the track,
    phi stays near 90 deg and psi sweeps the elevation (no keyhole); the lens follows the plane
    exactly and the joint rates are the spline derivatives of the sampled angles."""
    p = g.GimbalParams.balanced()
    t = np.linspace(-10.0, 10.0, 2001)
    plane = np.stack([70.0 * t, np.full_like(t, 10.0), np.full_like(t, 300.0)], axis=1)
    h = D.holding(p, g.FixedBase(), plane, t, strategy="track-aligned", azimuth=0.0)
    assert not h.exact
    lens = np.array([_zxz(x) for x in h.q])[:, :, 0]
    np.testing.assert_allclose(lens, plane / np.linalg.norm(plane, axis=1)[:, None], atol=1e-12)
    assert np.all(h.qd[:, 0] == 0.0)  # rho held
    assert np.max(np.abs(np.degrees(h.q[:, 1]) - 90.0)) < 2.0
    inner = slice(5, -5)
    fd = np.gradient(h.q[:, 2], t)
    np.testing.assert_allclose(h.qd[inner, 2], fd[inner], rtol=1e-3, atol=1e-5)
    assert h.min_pointing_index > 0.9
    # An azimuth-elevation mount holding phi at 90 deg meets the keyhole overhead.
    az_el = D.pointing_index(h.q, joints=(True, False, True))
    assert np.min(az_el) < 0.05
    # Given the line of sight's rates, the joint rates are exact; the spline's agree inside.
    speed = np.tile([70.0, 0.0, 0.0], (t.size, 1))
    ex = D.holding(p, g.FixedBase(), plane, t, strategy="track-aligned", azimuth=0.0,
                   target_rate=speed, target_acceleration=np.zeros_like(plane))  # fmt: skip
    assert ex.exact
    np.testing.assert_allclose(ex.q, h.q, atol=1e-12)
    dt = t[1] - t[0]
    d4 = (-ex.q[4:] + 8 * ex.q[3:-1] - 8 * ex.q[1:-3] + ex.q[:-4]) / (12 * dt)
    np.testing.assert_allclose(ex.qd[2:-2], d4, rtol=1e-6, atol=1e-8)
    d4 = (-ex.qd[4:] + 8 * ex.qd[3:-1] - 8 * ex.qd[1:-3] + ex.qd[:-4]) / (12 * dt)
    np.testing.assert_allclose(ex.qdd[2:-2], d4, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(h.qd[inner], ex.qd[inner], rtol=1e-3, atol=1e-5)


def test_a_held_orientation_at_lock_is_refused_when_the_file_is_loaded() -> None:
    from gimbal_rs import scenario

    text = (
        'name = "d"\n[time]\nt_end = 0.1\nn_out = 3\n'
        "[[designer.hold]]\nlabel = 'upright and level'\n"
    )
    with pytest.raises(scenario.ScenarioError, match="upright and level.*gimbal lock"):
        scenario.loads(text)


def test_inverse_dynamics_releases_the_gil_while_the_core_runs() -> None:
    """As simulate's test in test_api.py: a second thread sees the first one inside the core
    call twice, with time to run in between (impossible if the call held the GIL)."""
    import inspect
    import sys
    import threading

    src, first = inspect.getsourcelines(D.inverse_dynamics)
    line = first + next(i for i, s in enumerate(src) if "_core.inverse_dynamics(" in s)
    inside = threading.Event()
    seen = 0
    runner_id: list[int] = []
    n = 400_000
    q = np.tile([0.3, 0.5, -0.2], (n, 1))

    def watch() -> None:
        nonlocal seen
        while not inside.is_set() and runner.is_alive():
            frame = sys._current_frames().get(runner_id[0]) if runner_id else None
            if frame is not None and frame.f_code is D.inverse_dynamics.__code__ \
                    and frame.f_lineno == line:  # fmt: skip
                seen += 1
                if seen >= 2:
                    inside.set()
            threading.Event().wait(0.001)

    def work() -> None:
        runner_id.append(threading.get_ident())
        ready.wait()
        for _ in range(20):
            if inside.is_set():
                break
            D.inverse_dynamics(_params(), q, q, q, base=_BASES[2], t=np.zeros(n))

    ready = threading.Event()
    runner = threading.Thread(target=work)
    runner.start()
    watcher = threading.Thread(target=watch)
    ready.set()
    watcher.start()
    watcher.join()
    runner.join()
    assert inside.is_set(), f"seen inside the core {seen} times"


def test_hostile_designer_input_gets_typed_errors() -> None:
    p = g.GimbalParams.balanced()
    # Directions of any finite, non-zero size point the same way.
    np.testing.assert_allclose(
        D.pointing_angles([1e300, 1e300, 0.0]).q, D.pointing_angles([1.0, 1.0, 0.0]).q
    )
    np.testing.assert_allclose(
        D.pointing_angles([1e-300, 0.0, 1e-300]).q, D.pointing_angles([1.0, 0.0, 1.0]).q
    )
    bad = [
        lambda: D.camera_orientation("a", 0.0, 0.0),
        lambda: D.camera_orientation(np.nan, 0.0, 0.0),
        lambda: D.camera_orientation([0.0, 1.0], [0.0, 1.0, 2.0], 0.0),
        lambda: D.camera_angles(np.full((3, 3), np.nan)),
        lambda: D.camera_angles(np.eye(3), lock_tol=float("nan")),
        lambda: D.camera_angles(np.eye(3), g.FixedBase(), t=float("nan")),
        lambda: D.pointing_angles([np.inf, 0.0, 0.0]),
        lambda: D.pointing_angles([1.0, 0.0, 0.0], rho=float("nan")),
        lambda: D.inverse_dynamics(p, [0.0, np.nan, 0.0], [0.0] * 3, [0.0] * 3),
        lambda: D.inverse_dynamics(p, [0.0] * 3, [1e200] * 3, [0.0] * 3),
        lambda: D.linearize(p, [0.0, 0.1, 0.0], [1e200] * 3),
        lambda: D.linearize(p, [0.0, 0.1, 0.0], tau=[np.inf, 0.0, 0.0]),
        lambda: D.natural_frequencies(p, g.ForceDrivenBase()),
        lambda: D.natural_frequencies(g.GimbalParams(L2a=0.12, camera_offset=[0.0, 0.0, 0.1])),
        lambda: D.holding(p, None, np.eye(3), [0.0]),
        lambda: D.holding(p, None, np.ones((2, 2)), [0.0, 1.0]),
        lambda: D.holding_torque_map(p, [], [0.0]),
        lambda: D.holding_torque_map(p, np.zeros(1000), np.zeros(1000)),
        lambda: D.pointing_index([0.0, np.inf, 0.0]),
        lambda: D.pointing_index([0.0, 0.0, 0.0], joints=(True,)),
    ]
    for i, call in enumerate(bad):
        with pytest.raises(g.GimbalError):
            call()
            pytest.fail(f"case {i} did not raise")


@pytest.mark.parametrize("strategy", ["hold-rho", "track-aligned"])
def test_holding_a_fixed_direction_with_rho_held_is_exact(strategy: str) -> None:
    p = g.GimbalParams.balanced(damping=[0.01, 0.01, 0.01])
    base = _hand()
    d = np.array([0.8, 0.3, -0.4])
    t = np.linspace(0.0, 2.0, 2001)
    h = D.holding(p, base, d, t, strategy=strategy, rho=0.2, azimuth=0.4)
    assert h.exact and np.all(h.qd[:, 0] == 0.0) and np.all(h.qdd[:, 0] == 0.0)
    r_h = base.pose(t)[1]
    lens = (r_h @ np.array([_zxz(x) for x in h.q]))[:, :, 0]
    np.testing.assert_allclose(lens, np.broadcast_to(d / np.linalg.norm(d), lens.shape), atol=1e-12)
    dt = t[1] - t[0]

    def d4(y: np.ndarray) -> np.ndarray:  # fourth-order central differences, inner samples
        return (-y[4:] + 8 * y[3:-1] - 8 * y[1:-3] + y[:-4]) / (12 * dt)

    for k in (1, 2):
        np.testing.assert_allclose(h.qd[2:-2, k], d4(h.q[:, k]), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(h.qdd[2:-2, k], d4(h.qd[:, k]), rtol=1e-4, atol=1e-4)
    torques = [P.spline(t, h.tau[:, i]) for i in range(3)]
    r = g.simulate(p, h.q[0], h.qd[0], (0.0, 2.0), base=base, t_eval=t, torques=torques,
                   rtol=1e-10, atol=1e-12)  # fmt: skip
    assert r.success
    assert np.max(np.abs(r.d - d / np.linalg.norm(d))) < 1e-4


def test_inverse_kinematics_inverts_the_chain_at_random_poses() -> None:
    """Property: any camera orientation on any handle decomposes into joint angles (either
    branch) that rebuild it; any direction is reached by every strategy that can reach it."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    angle = st.floats(-math.pi, math.pi, allow_nan=False)

    @settings(max_examples=300, derandomize=True, database=None, deadline=None)
    @given(st.tuples(*[angle] * 6), st.sampled_from([1, -1]))
    def check(a: tuple[float, ...], branch: int) -> None:
        r_h = _rz(a[0]) @ _rx(a[1]) @ _rz(a[2])
        q = np.array(a[3:])
        r_c = r_h @ _zxz(q)
        got = D.camera_angles(r_c, r_h, branch=branch)
        np.testing.assert_allclose(r_h @ _zxz(got.q), r_c, atol=1e-9)
        np.testing.assert_allclose(r_h @ _zxz(got.alternate), r_c, atol=1e-9)
        assert got.flagged or branch * math.sin(got.q[1]) >= 0
        d = r_c[:, 0]
        for strategy in ("hold-rho", "track-aligned"):
            p = D.pointing_angles(d, r_h, strategy=strategy, rho=a[3], azimuth=a[4])
            np.testing.assert_allclose((r_h @ _zxz(p.q))[:, 0], d, atol=1e-9)

    check()


def test_holding_on_a_force_driven_base_follows_its_tilt_while_the_force_moves_the_slide() -> None:
    """The report's Lagrange case with a tilt: the joints that hold the camera follow theta(t)
    alone; the slide moves as F(t) makes it. simulate, driven by the held torques and the
    base's own force, keeps the camera at the target and the slide at the predicted x''."""
    p = g.GimbalParams.balanced(camera_offset=[0.02, 0.0, 0.09])
    base = g.ForceDrivenBase(force=P.sine(2.0, 1.5, offset=0.5), theta=P.sine(0.15, 0.8))
    target = D.camera_orientation(0.2, math.radians(-20.0), math.radians(10.0))
    t = np.linspace(0.0, 2.0, 2001)
    h = D.holding(p, base, target, t)
    assert h.exact and h.slide_acceleration is not None
    torques = [P.spline(t, h.tau[:, i]) for i in range(3)]
    q0 = np.append(h.q[0], 0.0)
    qd0 = np.append(h.qd[0], 0.0)
    r = g.simulate(p, q0, qd0, (0.0, 2.0), base=base, t_eval=t, torques=torques,
                   rtol=1e-10, atol=1e-12)  # fmt: skip
    assert r.success
    assert np.max(np.abs(r.R_C - target)) < 1e-4
    np.testing.assert_allclose(r.qdd[:, 3], h.slide_acceleration, atol=1e-3)
    # The fourth generalized force along the held motion is the base's own force.
    q4 = np.column_stack([h.q, r.q[:, 3]])
    qd4 = np.column_stack([h.qd, r.qd[:, 3]])
    qdd4 = np.column_stack([h.qdd, h.slide_acceleration])
    res = D.inverse_dynamics(p, q4, qd4, qdd4, t=t, base=base)
    np.testing.assert_allclose(res.tau[:, 3], base.force(t), atol=1e-9)
