"""control.tune (issue 25): tuned gains beat the shipped defaults on fresh hands while meeting
every constraint; the same seed gives the same tune; the hands, the attitude error, Ctrl-C and
the typed errors."""

from __future__ import annotations

import importlib
import math
import sys
from typing import Any

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, profiles
from gimbal_rs.base import PrescribedBase
from gimbal_rs.control.studies import MOTOR
from gimbal_rs.errors import InvalidParameterError, MissingDependencyError
from gimbal_rs.montecarlo import DisturbanceModel, recorded_motion

# the module (the package's attribute `tune` is the function)
tune_mod = importlib.import_module("gimbal_rs.control.tune")
P = g.GimbalParams.balanced()
# The stabilised scenario's shipped follow controller.
SHIPPED = control.AttitudeController(kp=20.0, kd=0.5, target="follow", rate=1000.0,
                                     feedforward="gravity")  # fmt: skip
FREE = {"kp": (5.0, 400.0), "kd": (0.05, 10.0)}


@pytest.fixture(scope="module")
def tuned() -> control.TuneResult:
    return control.tune(P, MOTOR, SHIPPED, free=FREE, n=24, t_end=1.5, iterations=6, seed=1)


def test_tuned_beats_the_shipped_defaults_on_fresh_hands(tuned: control.TuneResult) -> None:
    assert tuned.feasible and not tuned.interrupted and tuned.iterations == 6
    new, old = tuned.fresh["tuned"], tuned.fresh["initial"]
    assert tuned.fresh_seed != tuned.seed
    assert new.jitter < 0.8 * old.jitter, (new, old)
    # every constraint, on the fresh hands too
    assert new.gain_margin >= tune_mod.GAIN_MARGIN and new.phase_margin >= tune_mod.PHASE_MARGIN
    assert new.saturated <= 1.0 and new.failed == 0
    # the tuned controller is the best feasible candidate, and analyze agrees on its margins
    best = min((c for c in tuned.candidates if c.feasible), key=lambda c: c.figures.jitter)
    assert best.gains == tuned.gains
    la = control.analyze(P, MOTOR, tuned.controller, tune_mod.START_POSE)
    assert la.stable and la.gain_margin >= 6.0 and la.phase_margin >= 45.0
    assert {k: getattr(tuned.controller, k) for k in FREE} == tuned.gains
    for k, (lo, hi) in FREE.items():
        assert all(lo * (1 - 1e-12) <= c.gains[k] <= hi * (1 + 1e-12) for c in tuned.candidates)


def test_pareto_front_and_baseline(tuned: control.TuneResult) -> None:
    front = tuned.pareto
    assert front and all(c.feasible for c in front)
    power = [c.figures.power for c in front]
    jit = [c.figures.jitter for c in front]
    assert power == sorted(power) and jit == sorted(jit, reverse=True)
    for c in tuned.candidates:  # nothing feasible beats a front point on both
        if c.feasible:
            assert not any(c.figures.power < f.figures.power and c.figures.jitter < f.figures.jitter
                           for f in front)  # fmt: skip
    # the baseline: half the kp at which analyze first finds the loop unstable
    kb = tuned.baseline.kp  # type: ignore[attr-defined]
    assert control.analyze(P, MOTOR, SHIPPED.__class__(**{**_fields(SHIPPED), "kp": kb}),
                           tune_mod.START_POSE).stable  # fmt: skip
    ring = _with_kp(2.0 * kb)
    assert not control.analyze(P, MOTOR, ring, tune_mod.START_POSE).stable
    assert control.analyze(P, MOTOR, _with_kp(2.0 * kb / 1.25), tune_mod.START_POSE).stable
    text = tuned.markdown()
    assert "| tuned |" in text and "| baseline |" in text and "Pareto" in text


def _fields(c: Any) -> dict[str, Any]:
    from dataclasses import fields

    return {f.name: getattr(c, f.name) for f in fields(c)}


def _with_kp(kp: float) -> control.AttitudeController:
    return control.AttitudeController(**{**_fields(SHIPPED), "kp": kp})


def test_same_seed_same_tune() -> None:
    kw: dict[str, Any] = dict(free=FREE, n=6, t_end=0.5, iterations=2)
    a = control.tune(P, MOTOR, SHIPPED, seed=3, **kw)
    b = control.tune(P, MOTOR, SHIPPED, seed=3, **kw)
    c = control.tune(P, MOTOR, SHIPPED, seed=4, **kw)
    assert [x.gains for x in a.candidates] == [x.gains for x in b.candidates]
    assert a.gains == b.gains and a.fresh == b.fresh
    assert [x.gains for x in a.candidates] != [x.gains for x in c.candidates]


def test_margins_cover_every_pose_and_design_of_the_spread() -> None:
    nose = P.replace(camera_offset=(0.015, 0.0, 0.10))
    weak = control.Motor(torque_limit=1.2, armature=2e-5, viscous=1e-3, kt=0.2, resistance=8.0)
    poses = [(0.0, 1.2, 0.0), (0.3, 1.9, -0.2)]
    r = control.tune(P, MOTOR, SHIPPED, free=FREE, n=2, t_end=0.3, iterations=1, popsize=3,
                     poses=poses, spread=[nose, (P, weak)])  # fmt: skip
    assert r.meta["designs"] == 3 and len(r.meta["poses"]) == 3
    for c in r.candidates:
        ctl = _with_gains(c.gains)
        las = [control.analyze(p, m, ctl, q) for p, m in ((P, MOTOR), (nose, MOTOR), (P, weak))
               for q in (tune_mod.START_POSE, *poses)]  # fmt: skip
        assert c.figures.gain_margin == min(la.gain_margin for la in las)
        assert c.feasible == (all(la.stable for la in las) and c.figures.gain_margin >= 6.0
                              and min(la.phase_margin for la in las) >= 45.0
                              and c.figures.saturated <= 1.0)  # fmt: skip


def _with_gains(gains: dict[str, float]) -> control.AttitudeController:
    return control.AttitudeController(**{**_fields(SHIPPED), **gains})


def test_hands_are_common_random_numbers() -> None:
    model = DisturbanceModel.default()
    a, b = tune_mod.hands(model, 5, 7), tune_mod.hands(model, 3, 7)
    t = np.linspace(0.0, 1.0, 11)
    for x, y in zip(a[:3], b, strict=True):  # hand i depends on (seed, i) only
        np.testing.assert_array_equal(x.pose(t)[1], y.pose(t)[1])
    c = tune_mod.hands(model, 1, 8)[0]
    assert not np.array_equal(a[0].pose(t)[1], c.pose(t)[1])
    # every default channel moves, within the model's amplitude bounds (deg: hold + rotation)
    _, r = a[0].pose(np.linspace(0.0, 5.0, 2001))
    roll = np.degrees(np.arctan2(r[:, 2, 1], r[:, 2, 2]))
    assert 0 < np.ptp(roll) <= 2 * (0.5 + 4.0)


def test_hands_follow_the_core_s_laws() -> None:
    # the tuning hands are drawn in numpy with the core's laws: their population's statistics
    # (handle rotation, rate, the camera's peak force from the translations' tremor) match the
    # Monte Carlo's own hands (another stream, so as distributions, within their spread)
    n = 300
    b = tune_mod.hands(DisturbanceModel.default(), n, 0)
    ours = g.run_batch(P.replace(damping=(0.002,) * 3), np.tile(tune_mod.START_POSE, (n, 1)),
                       base=b, t_end=2.0)  # fmt: skip
    core = g.monte_carlo(P, n, seed=0, t_end=2.0,
                         initial=g.montecarlo.Initial(mode="given", q=tune_mod.START_POSE))
    for c in ("handle_rotation_max", "handle_rate_rms", "f_cam_peak"):
        np.testing.assert_allclose(np.percentile(ours[c], [10, 50, 90]),
                                   np.percentile(core[c], [10, 50, 90]), rtol=0.1)  # fmt: skip


def test_attitude_error_is_the_handle_rotation_for_hold() -> None:
    # a camera locked to the handle (q constant): under "hold" its error is the handle's yaw
    # from the start; under "follow" the yaw less its lagged heading
    t = np.linspace(0.0, 2.0, 801)
    base = PrescribedBase(yaw=profiles.sine(0.05, 1.0, 0.3))
    q = np.tile([0.0, math.pi / 2, 0.0], (1, len(t), 1))
    hold = control.AttitudeController(kp=1.0, kd=0.1, target="hold")
    e = tune_mod.attitude_error_rms(hold, [base], t, q)
    yaw = 0.05 * np.sin(2 * math.pi * t + 0.3)
    assert e[0] == pytest.approx(np.degrees(np.sqrt(np.mean((yaw - yaw[0]) ** 2))), rel=1e-9)
    fol = tune_mod.attitude_error_rms(SHIPPED, [base], t, q)
    assert 0 < fol[0] < e[0]


def test_ctrl_c_returns_the_best_so_far(monkeypatch: pytest.MonkeyPatch) -> None:
    real = tune_mod._Scorer.figures
    calls = {"n": 0}

    def figures(self: Any, c: Any, m: Any, *rest: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:  # on whichever lane runs the third candidate
            raise KeyboardInterrupt
        return real(self, c, m, *rest)

    monkeypatch.setattr(tune_mod._Scorer, "figures", figures)
    r = control.tune(P, MOTOR, SHIPPED, free=FREE, n=4, t_end=0.5, iterations=50, seed=2)
    assert r.interrupted and r.iterations < 50
    assert r.feasible and r.gains in [c.gains for c in r.candidates if c.feasible]
    assert set(r.fresh) == {"tuned", "initial", "baseline"}


def test_progress_bar(capsys: pytest.CaptureFixture[str]) -> None:
    control.tune(P, MOTOR, SHIPPED, free={"kp": (5.0, 50.0)}, n=2, t_end=0.3, iterations=1,
                 popsize=2, progress=True)  # fmt: skip
    assert "tune" in capsys.readouterr().err


@pytest.mark.parametrize("kw, match", [
    ({"free": {}}, "free"),
    ({"free": {"kq": (1.0, 2.0)}}, "not a number of AttitudeController"),
    ({"free": {"target": (1.0, 2.0)}}, "not a number"),
    ({"free": {"kp": (0.0, 2.0)}}, "0 < low < high"),
    ({"free": {"kp": (3.0, 2.0)}}, "0 < low < high"),
    ({"free": {"kp": (1.0, math.inf)}}, "kp"),
    ({"free": {"kp": "ab"}}, "kp"),
    ({"free": FREE, "n": 0}, "n"),
    ({"free": FREE, "iterations": -1}, "iterations"),
    ({"free": FREE, "q0": [0.0, 1.0]}, "q0"),
    ({"free": FREE, "poses": [[0.0, float("nan"), 0.0]]}, "poses"),
    ({"free": FREE, "spread": [3.0]}, "spread"),
    ({"free": FREE, "spread": [(P,)]}, "spread"),
    ({"free": FREE, "spread": [(MOTOR, P)]}, "spread"),
    ({"free": FREE, "t_end": 0.0}, "t_end"),
])  # fmt: skip
def test_bad_input_is_a_typed_error(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        control.tune(P, MOTOR, SHIPPED, **kw)


def test_refused_controllers_and_hands(tmp_path: Any) -> None:
    point = control.AttitudeController(kp=1.0, kd=0.1, target="point", direction=[1, 0, 0])
    with pytest.raises(InvalidParameterError, match="point"):
        control.tune(P, MOTOR, point, free=FREE)
    custom = control.CustomController(func=lambda t, y: (0.0, 0.0, 0.0), rate=100.0)
    with pytest.raises(InvalidParameterError, match="must be a control.AttitudeController"):
        control.tune(P, MOTOR, custom, free=FREE)  # type: ignore[arg-type]
    pid = control.JointPID(kp=1.0, kd=0.1)
    with pytest.raises(InvalidParameterError, match="must be a control.AttitudeController"):
        control.tune(P, MOTOR, pid, free=FREE)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="GimbalParams"):
        control.tune("balanced", MOTOR, SHIPPED, free=FREE)  # type: ignore[arg-type]
    f = tmp_path / "m.csv"
    f.write_text("t,px,py,pz,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0.01\n2,0,0,0,0,0,0\n")
    rec = DisturbanceModel(components=(), recorded=recorded_motion(f))
    with pytest.raises(InvalidParameterError, match="recorded"):
        control.tune(P, MOTOR, SHIPPED, free=FREE, hands_model=rec)


def test_missing_cma_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(MissingDependencyError, match=r"gimbal_rs\[tune\]"):
        control.tune(P, MOTOR, SHIPPED, free=FREE)


TUNE_FILE = """angle_unit = "deg"
[tune]
scenario = "stabilised"
variant = "nose-heavy 15 mm, motors on"
free = { kp = [5, 400], kd = [0.05, 10] }
n = 4
t_end = 0.4
iterations = 1
popsize = 2
poses = [[0, 60, 0]]
"""


def test_tune_file_on_the_command_line(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    from gimbal_rs import cli
    from gimbal_rs.studies import loader

    f = tmp_path / "t.toml"
    f.write_text(TUNE_FILE)
    params, motors, ctl, kw = tune_mod.load_tune(f)
    v = [x for x in loader.load("stabilised").variants if x.label.startswith("nose")][0]
    assert params == v.params and ctl == v.controller
    assert kw["poses"] == [pytest.approx((0.0, math.radians(60), 0.0))]
    assert kw["q0"] == tuple(v.q0[:3]) and kw["n"] == 4
    assert cli.main(["tune", str(f), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "| tuned |" in out and "| initial |" in out and "Pareto" in out


@pytest.mark.parametrize("text, match", [
    ("[tune]\nfree = { kp = [1, 2] }\nsped = 3\n", "sped: unknown key"),
    ("[tune]\nn = 3\n", "needs free"),
    ("angle_unit = 'grad'\n[tune]\nfree = { kp = [1, 2] }\n", "angle_unit"),
    ("[tune]\nfree = { kp = [1, 2] }\nvariant = 'nope'\n", "no variant labelled 'nope'"),
    ("[tune]\nfree = { kp = [1, 2] }\nscenario = 'no_such'\n", "no_such"),
    ("[tune]\nfree = { kp = [1, 2] }\nposes = [[0, 1]]\n", "poses"),
    ("[tun]\nfree = 1\n", r"\[tune\] table"),
    ("[tune\n", "TOML"),
])  # fmt: skip
def test_bad_tune_files(tmp_path: Any, capsys: pytest.CaptureFixture[str], text: str,
                        match: str) -> None:  # fmt: skip
    from gimbal_rs import cli

    f = tmp_path / "t.toml"
    f.write_text(text)
    with pytest.raises(InvalidParameterError, match=match):
        tune_mod.load_tune(f)
    assert cli.main(["tune", str(f)]) == 1
    assert capsys.readouterr().err.startswith("gimbal-rs tune: error:")
    assert cli.main(["tune", str(tmp_path / "missing.toml")]) == 1
