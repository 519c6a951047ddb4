"""Contracts of the compiled core as the Python layer meets it (issue 22, helper R): any NumPy
layout through the binding, one verdict on non-finite outputs in both engines, finite
statistics, Ctrl-C inside the core's long loops, one rule per solver option, and the field
names the API uses in the core's messages."""

from __future__ import annotations

import math
import signal
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import _core, control
from gimbal_rs import montecarlo as mc
from gimbal_rs import montecarlo_cli as mc_cli
from gimbal_rs.errors import InvalidParameterError, SaturationWarning
from gimbal_rs.studies.schema import ScenarioError

P = g.GimbalParams()
PARAMS = P.to_array()
FIXED = g.FixedBase().spec()
Q0 = np.array([0.1, 0.4, -0.2])
QD0 = np.array([0.0, 0.3, 0.0])


def _layouts(v: np.ndarray) -> dict[str, np.ndarray]:
    """The same values as a column of a 2-D array, reversed twice (negative stride), with a
    step of 3, read-only: none of them C-contiguous except the last."""
    col = np.zeros((v.size, 2))
    col[:, 1] = v
    rev = np.ascontiguousarray(v[::-1])[::-1]
    wide = np.zeros(3 * v.size)
    wide[::3] = v
    ro = v.copy()
    ro.flags.writeable = False
    return {"column": col[:, 1], "negative": rev, "step": wide[::3], "readonly": ro}


# -- 1. any NumPy layout through the binding ---------------------------------------------------


def test_binding_takes_views_negative_strides_and_read_only_arrays():
    m0, f0 = _core.mass_and_forcing(PARAMS, FIXED, Q0, QD0, 0.0)
    r0 = _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.05)
    t = np.linspace(0.0, 0.05, 7)
    for name, (p, q, qd, tt) in {
        k: (a, b, c, d)
        for (k, a), b, c, d in zip(
            _layouts(PARAMS).items(),
            _layouts(Q0).values(),
            _layouts(QD0).values(),
            _layouts(t).values(),
            strict=True,
        )
    }.items():
        _core.validate_params(p)
        m, f = _core.mass_and_forcing(p, FIXED, q, qd, 0.0)
        np.testing.assert_array_equal(m, m0, err_msg=name)
        np.testing.assert_array_equal(f, f0, err_msg=name)
        r = _core.simulate(p, FIXED, q, qd, 0.0, 0.05)
        np.testing.assert_array_equal(r["q"], r0["q"], err_msg=name)
        atol = _layouts(np.full(6, 1e-9))[name]
        r = _core.simulate(p, FIXED, q, qd, 0.0, 0.05, t_eval=tt, atol=atol)
        assert r["t"].shape == (7,)
        out = _core.outputs(p, FIXED, tt, np.tile(q, 7), np.tile(qd, 7))
        assert np.isfinite(out["d"]).all()
        prof = _core.profile_eval(("constant", [0.5], []), tt)
        np.testing.assert_array_equal(prof[0], 0.5)
        eq = _core.equilibrium(p, FIXED, [0.0, 0.5, 0.0])
        assert np.isfinite(eq["q"]).all()
        tau = _core.inverse_dynamics(p, FIXED, tt, np.tile(q, 7), np.tile(qd, 7), np.tile(qd, 7))
        assert tau["tau"].shape == (7, 3)


def test_binding_takes_views_in_the_designer_and_fortran_batches():
    eye = np.tile(np.eye(3).reshape(-1), 4)
    base = np.zeros((eye.size, 2))
    base[:, 0] = eye
    a = _core.camera_angles(base[:, 0], base[::-1, 0][::-1])
    b = _core.camera_angles(eye, eye)
    np.testing.assert_array_equal(a["q"], b["q"])
    d = np.tile([1.0, 0.0, 0.2], 4)
    dv = np.zeros((d.size, 3))
    dv[:, 2] = d
    a = _core.pointing_angles(dv[:, 2], eye, "hold-rho")
    np.testing.assert_array_equal(a["q"], _core.pointing_angles(d, eye, "hold-rho")["q"])
    job = mc.run_batch(P, [[0.1, 0.4, 0.0], [0.0, 0.5, 0.1]], t_end=0.02)
    q = np.asfortranarray([[0.1, 0.4, 0.0], [0.0, 0.5, 0.1]])
    r = mc.run_batch(P, q[::-1][::-1], t_end=0.02)
    np.testing.assert_array_equal(r["camera_rotation_max"], job["camera_rotation_max"])


@pytest.mark.parametrize(
    "bad",
    [
        np.array([0.1, 0.4, -0.2], dtype=np.float32),
        np.array([0, 1, 0]),
        np.array([[0.1, 0.4, -0.2]]),
        np.array([1 + 0j, 0, 0]),
        [0.1, 0.4, -0.2],
    ],
    ids=["float32", "int64", "2-D", "complex", "list"],
)
def test_wrong_dtype_or_shape_at_the_binding_is_a_typed_error_naming_the_argument(bad):
    with pytest.raises(InvalidParameterError, match=r"invalid q0 = .*float64"):
        _core.simulate(PARAMS, FIXED, bad, QD0, 0.0, 0.05)
    with pytest.raises(InvalidParameterError, match=r"invalid qd = "):
        _core.mass_and_forcing(PARAMS, FIXED, Q0, bad, 0.0)
    with pytest.raises(InvalidParameterError, match=r"invalid t = "):
        _core.profile_eval(("constant", [0.5], []), bad)


def test_wrong_dtype_of_a_batch_state_is_a_typed_error():
    from gimbal_rs.montecarlo._spec import _job

    spec = _job(0.01, None, "steps", False, 1e-6, 1e-9, None, math.inf, 1000, "lanes", "RK45")
    with pytest.raises(InvalidParameterError, match="invalid q0 = a 2-D array of dtype int64"):
        _core.mc_batch(PARAMS[None, :], FIXED, np.zeros((1, 3), dtype=np.int64),
                       np.zeros((1, 3)), spec)  # fmt: skip
    with pytest.raises(InvalidParameterError, match="invalid params = a 1-D array"):
        _core.mc_batch(PARAMS, FIXED, np.zeros((1, 3)), np.zeros((1, 3)), spec)


# -- 2. one verdict on non-finite motors' and controller's outputs -------------------------------


TINY_KT = control.Motor(torque_limit=1.0, kt=1e-300, resistance=1.0)
TINY_KT_NO_R = control.Motor(torque_limit=1.0, kt=1e-320)
PID = control.JointPID(kp=2.0, kd=0.1, reference=(0.0, 0.3, 0.0))


@pytest.mark.parametrize(
    ("motor", "output"), [(TINY_KT, "power"), (TINY_KT_NO_R, "current")], ids=["power", "current"]
)
def test_tiny_kt_fails_the_run_in_simulate_and_in_the_lanes_alike(motor, output):
    r = g.simulate(P, [0.0, 0.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.05), motors=motor, controller=PID)
    assert r.status == -1
    assert f"output {output} is not finite" in r.message and "kt too small" in r.message
    assert r.t_failed is not None and 0.0 <= r.t_failed <= 0.05
    # What is kept is finite, up to the failure.
    for name in ("tau_cmd", "tau", "current", "power", "attitude_error", "integral"):
        assert np.isfinite(getattr(r.control, name)).all(), name
    for engine in ("lanes", "scalar"):
        b = mc.run_batch(P, [[0.0, 0.2, 0.0]], t_end=0.05, motors=motor, controller=PID,
                         engine=engine)  # fmt: skip
        assert list(b["status"]) == [-1], engine
        msg = b["message"][0]
        assert f"output {output} is not finite" in msg and "kt too small" in msg, msg
        # Both engines name the same output at the same time.
        assert msg == r.message


def test_extreme_continuous_gain_fails_instead_of_an_inf_command():
    pid = control.JointPID(kp=1e308, kd=0.0, reference=(0.0, 3.0, 0.0), rate=None)
    m = control.Motor(torque_limit=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SaturationWarning)  # the command is beyond the limit
        r = g.simulate(P, [0.0, 0.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.01), motors=m,
                       controller=pid, max_steps=2000)  # fmt: skip
    # The command is inf from t = 0: that failure comes before the step limit's.
    assert r.status == -1 and "output tau_cmd is not finite" in r.message
    assert "gains" in r.message and r.t_failed == 0.0
    for engine in ("lanes", "scalar"):
        b = mc.run_batch(P, [[0.0, 0.2, 0.0]], t_end=0.01, motors=m, controller=pid,
                         max_steps=2000, engine=engine)  # fmt: skip
        assert list(b["status"]) == [-1] and b["message"][0] == r.message


# -- 3. statistics never inf or NaN --------------------------------------------------------------


def test_no_handle_rotation_drops_rotation_transmission_and_summary_is_finite():
    r = mc.run_batch(P, [[0.0, 0.3, 0.0], [0.1, 0.5, 0.0]], t_end=0.01)
    assert r.ok.all()
    assert "rotation_transmission" not in r.columns
    assert any("rotation_transmission" in n for n in r.notes)
    with pytest.raises(g.UnknownNameError, match="handle of a successful sample does not rotate"):
        r["rotation_transmission"]
    for shown in (False, True):
        s = r.summary(shown=shown)
        assert s and "rotation_transmission" not in s
        for row in s.values():
            assert all(math.isfinite(x) for x in row.values()), row
    # Every numeric column of a status-0 row is finite.
    for c in r.columns:
        col = r[c]
        if col.dtype.kind in "biuf":
            assert np.isfinite(col[r.ok]).all(), c


def test_a_batch_with_handle_rotation_keeps_the_ratio():
    r = mc.monte_carlo(g.GimbalParams(), 2, t_end=0.05, seed=3)
    assert r.ok.all() and "rotation_transmission" in r.columns and not r.notes


def test_summary_leaves_out_columns_without_a_success_and_never_overflows():
    r = mc.run_batch(P, [[0.0, 0.3, 0.0]], t_end=0.01)
    t = dict(r.table)
    t["status"] = np.array([-1], dtype=np.int32)
    assert mc.MonteCarloResult(table=t).summary() == {}
    big = dict(r.table)
    big["sample"] = np.arange(2)
    for k, v in r.table.items():
        big[k] = np.concatenate([v, v])
    big["f_cam_peak"] = np.array([1.7e308, 1.7e308])
    s = mc.MonteCarloResult(table=big).summary(["f_cam_peak"])
    assert s["f_cam_peak"]["mean"] == pytest.approx(1.7e308)
    assert all(math.isfinite(x) for x in s["f_cam_peak"].values())


# -- 4. Ctrl-C inside the core's long loops ------------------------------------------------------


def _interrupt_after(seconds: float) -> list[float]:
    sent: list[float] = []

    def fire() -> None:
        sent.append(time.perf_counter())
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)  # type: ignore[arg-type]

    threading.Timer(seconds, fire).start()
    return sent


@pytest.mark.parametrize("which", ["pointing_angles", "camera_angles", "inverse_dynamics"])
def test_designer_core_loops_stop_promptly_on_ctrl_c(which):
    n = 2_000_000
    eye = np.tile(np.eye(3).reshape(-1), n)
    d = np.tile([1.0, 0.0, 0.2], n)
    t = np.linspace(0.0, 1.0, n)
    z = np.zeros(3 * n)
    calls = {
        "pointing_angles": lambda: _core.pointing_angles(d, eye, "level"),
        "camera_angles": lambda: _core.camera_angles(eye, eye),
        "inverse_dynamics": lambda: _core.inverse_dynamics(PARAMS, FIXED, t, z + 0.5, z, z),
    }
    start = time.perf_counter()
    calls[which]()
    full = time.perf_counter() - start
    sent = _interrupt_after(min(0.3, full / 3))
    with pytest.raises(KeyboardInterrupt):
        calls[which]()
        time.sleep(5)  # the signal must have come during the call
    latency = time.perf_counter() - sent[0]
    # Generous on a loaded 2-core VM: the poll is 10 ms, the full call takes seconds.
    assert latency < max(0.5, 0.25 * full), (latency, full)


@pytest.mark.parametrize("which", ["monte_carlo", "run_batch"])
def test_a_huge_batch_stops_within_tens_of_milliseconds_of_ctrl_c_and_keeps_its_samples(which):
    # Issue 22: the latency grew with n (115-760 ms at 400,000 samples) because the core built
    # its table and Python its columns after the cancel. The core now fills a table allocated
    # before the run, handed over without a copy; a million samples stop as fast as a few.
    n = 1_000_000
    run = {
        "monte_carlo": lambda: mc.monte_carlo(P, n, t_end=0.05),
        "run_batch": lambda: g.run_batch(P, np.tile([0.0, 0.3, 0.0], (n, 1)), t_end=0.05),
    }[which]
    sent = _interrupt_after(1.0)
    with pytest.raises(mc.MonteCarloInterrupted) as e:
        run()
        time.sleep(5)  # the signal must have come during the call
    latency = time.perf_counter() - sent[0]
    r = e.value.result
    status = r.table["status"]
    done = status != mc.STATUS["not_run"]
    assert len(r) == n and 0 < done.sum() < n
    assert np.all(status[done] == 0) and np.isfinite(r.table["camera_rotation_max"][done]).all()
    assert np.isnan(r.table["camera_rotation_max"][~done]).all()
    # Stopped part-way or never started: the same row, the same message.
    assert set(r.table["message"][~done]) == {"not run: the batch was cancelled"}
    # The target is 50 ms; generous for a loaded 2-core VM (it was 0.9 s at this size).
    assert latency < 0.25, latency


HELD = g.camera_orientation(0.0, 0.6)


def test_holding_is_interruptible():
    n = 400_000
    t = np.linspace(0.0, 1.0, n)
    base = g.PrescribedBase(pitch=g.profiles.sine(0.05, 2.0))
    start = time.perf_counter()
    g.holding(P, base, HELD, t)
    full = time.perf_counter() - start
    sent = _interrupt_after(min(0.3, full / 3))
    with pytest.raises(KeyboardInterrupt):
        g.holding(P, base, HELD, t)
        time.sleep(5)
    assert time.perf_counter() - sent[0] < max(0.5, 0.25 * full), full


# -- 5. one rule per solver option ---------------------------------------------------------------


STUDY = """
[params]
preset = "balanced"
[time]
t_end = 0.01
[solver]
{line}
"""


@pytest.mark.parametrize(
    ("key", "value", "ok"),
    [
        ("atol", 0.0, False),
        ("atol", -1e-9, False),
        ("atol", 1e-12, True),
        ("rtol", 0.0, False),
        ("rtol", 2.0, True),
        ("rtol", 1e-6, True),
        ("max_steps", 0, False),
        ("max_steps", -3, False),
        ("max_steps", 2 * 10**9, True),
        ("max_steps", 2**53, True),
        ("max_steps", 2**53 + 1, False),
        ("first_step", 0.0, False),
        ("max_step", 0.0, False),
    ],
)
def test_api_and_study_file_apply_one_rule_with_one_message(tmp_path: Path, key, value, ok):
    from gimbal_rs.studies import loader

    kw = {key: value}
    try:
        g.simulate(P, Q0, QD0, (0.0, 0.001), **kw)
        api = None
    except InvalidParameterError as e:
        api = str(e)
    src = STUDY.format(line=f"{key} = {value!r}")
    try:
        loader.loads(src, source="s.toml")
        f = None
    except ScenarioError as e:
        f = str(e)
    if ok:
        assert api is None and f is None, (api, f)
    else:
        assert api is not None and f is not None
        assert api in f, (api, f)
        assert f"solver.{key}" in f
    # A Monte Carlo study file's [solver] table too (it has no first_step).
    if key != "first_step":
        text = (Path(g.__file__).parent / "scenarios/montecarlo/mc_stabilised.toml").read_text()
        solver = "[solver]\nrtol = 1e-6\natol = 1e-9\n"
        assert solver in text
        mine = {"rtol": 1e-6, "atol": 1e-9, key: value}
        lines = "".join(f"{k} = {v!r}\n" for k, v in mine.items())
        try:
            mc_cli.loads(text.replace(solver, "[solver]\n" + lines), source="m.toml")
            fm = None
        except ScenarioError as e:
            fm = str(e)
        if ok:
            assert fm is None, fm
        else:
            assert fm is not None and api in fm and f"solver.{key}" in fm, (api, fm)
    # The core's check says the same.
    opts = {"rtol": 1e-6, "atol": [1e-9], "first_step": None, "max_step": math.inf,
            "max_steps": 100, **{key: [value] if key == "atol" else value}}  # fmt: skip
    if ok:
        _core.check_solver_options(**opts)
    else:
        with pytest.raises(InvalidParameterError) as e:
            _core.check_solver_options(**opts)
        assert str(e.value) == api


def test_max_steps_limit_is_the_cores():
    from gimbal_rs.simulate import MAX_STEPS_LIMIT

    assert MAX_STEPS_LIMIT == _core.SOLVER_MAX_STEPS == 2**53


# -- 6. the core names fields as the API does -----------------------------------------------------


def test_core_messages_use_the_api_field_names():
    ctl = {"motors": [None, (1.0, 0.0, 0.0, 0.0, -1.0, None, None, None, 0.0, "link"), None],
           "controller": None}
    with pytest.raises(InvalidParameterError, match=r"motors\[1\]\.coulomb_width"):
        _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.01, control=ctl)
    with pytest.raises(InvalidParameterError, match=r"JointStop\.lower, JointStop\.upper"):
        _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.01, stops=[(1, 0.5, 0.2, 1.0)])
    with pytest.raises(InvalidParameterError, match=r"JointStop\.restitution"):
        _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.01, stops=[(1, -1.0, 1.0, 2.0)])
    with pytest.raises(InvalidParameterError, match=r"JointStop\.joint"):
        _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.01, stops=[(5, -1.0, 1.0, 1.0)])
    # The core's spec of a valid controller (its layout is the binding's), with a bad
    # orientation put in where a caller of _core could.
    good = control.AttitudeController(kp=1.0, kd=0.1).spec()
    law = list(good["law"])
    law[5] = [2.0, 0, 0, 0, 1, 0, 0, 0, 1]
    spec = {"motors": [None, None, None], "controller": {**good, "law": tuple(law)}}
    with pytest.raises(InvalidParameterError, match=r"controller\.orientation"):
        _core.simulate(PARAMS, FIXED, Q0, QD0, 0.0, 0.01, control=spec)
