"""Issue 22's last Python defects ("What users trip over"): a hand-built Distribution checked
where it is made, a controller rate drawn from a law checked against the run's span before any
sample, the rtol floor warned about, one model of the sampled loop, one count rule for
``--frames``, and ``gimbal-rs run``'s finished simulations kept through a Ctrl-C while their
files are written."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from gimbal_rs import cli
from gimbal_rs import montecarlo as mc
from gimbal_rs._validate import count
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.studies.objects import MAX_FRAMES


# -- 1. a Distribution built by hand is checked where it is made ------------------------------
@pytest.mark.parametrize(
    ("kind", "args", "built"),
    [
        ("normal", (0.0, -1.0), lambda: mc.normal(0.0, -1.0)),
        ("uniform", (2.0, 1.0), lambda: mc.uniform(2.0, 1.0)),
        ("triangular", (0.0, 2.0, 1.0), lambda: mc.triangular(0.0, 2.0, 1.0)),
        ("truncnormal", (0.0, 1.0, 1.0, 0.0), lambda: mc.truncnormal(0.0, 1.0, 1.0, 0.0)),
        ("normal", (math.nan, 1.0), lambda: mc.normal(math.nan, 1.0)),
        ("normal", (math.inf, 1.0), lambda: mc.normal(math.inf, 1.0)),
        ("normal", (10**400, 1.0), lambda: mc.normal(10**400, 1.0)),
        ("fixed", (math.nan,), lambda: mc.fixed(math.nan)),
        ("fixed", (-(10**400),), lambda: mc.fixed(-(10**400))),
        ("choice", (), lambda: mc.choice([])),
        ("normal", ("0.1", 1.0), lambda: mc.normal("0.1", 1.0)),  # type: ignore[arg-type]
        ("uniform", (0.0, True), lambda: mc.uniform(0.0, True)),
        ("choice", (1.0, 2j), lambda: mc.choice([1.0, 2j])),  # type: ignore[list-item]
        ("triangular", (0.0, None, 1.0), lambda: mc.triangular(0.0, None, 1.0)),  # type: ignore[arg-type]
    ],
)
def test_a_hand_built_distribution_is_refused_as_a_built_one(kind, args, built) -> None:
    with pytest.raises(InvalidParameterError) as by_hand:
        mc.Distribution(kind, args)
    with pytest.raises(InvalidParameterError) as by_builder:
        built()
    assert str(by_hand.value) == str(by_builder.value)


@pytest.mark.parametrize(
    ("kind", "args", "match"),
    [
        ("normal", (0.0,), "a normal distribution takes 2: mean, sd"),
        ("uniform", (0.0, 1.0, 2.0), "a uniform distribution takes 2: low, high"),
        ("fixed", (), "a fixed distribution takes 1: value"),
        ("bogus", (1.0,), "expected fixed, uniform, normal, truncnormal, lognormal"),
        ("normal", (np.array([1.0]), 1.0), "expected a real number, not an array"),
        ("normal", (object(), 1.0), "normal: mean = <object"),
        (3, (1.0,), "kind = 3: expected the name of a law"),
        ("normal", 5.0, "args = 5.0: expected a tuple of numbers"),
        ("normal", "01", "args = '01': expected a tuple of numbers"),
    ],
)
def test_a_hand_built_law_of_the_wrong_shape_or_kind_is_refused(kind, args, match) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        mc.Distribution(kind, args)


def test_a_hand_built_distribution_is_usable_as_a_built_one() -> None:
    # numbers of any real type, a list for the tuple: kept as floats (hashable, comparable).
    d = mc.Distribution("normal", [np.float32(0.5), np.int64(2)])  # type: ignore[arg-type]
    assert d == mc.normal(0.5, 2.0) and type(d.args) is tuple
    assert all(type(a) is float for a in d.args) and hash(d) == hash(mc.normal(0.5, 2.0))
    assert mc.Distribution("choice", (1, 2, 3)) == mc.choice([1, 2, 3])
    # The laws the package builds itself (the core's default hand, scaled components).
    hand = mc.DisturbanceModel.default()
    assert hand.spec()
    assert [c.scaled(-2.0).amplitude for c in hand.components]


def test_a_config_table_with_a_missing_number_names_it() -> None:
    # The median form of a lognormal filled a missing sigma with NaN and the core then said
    # "every number must be finite"; it is named as the other laws' missing numbers are.
    with pytest.raises(InvalidParameterError, match=r"vary\.mc: .*missing \['sigma'\]"):
        mc.as_distribution({"dist": "lognormal", "median": 1.0}, "vary.mc")
    with pytest.raises(InvalidParameterError, match=r"vary\.mc: .*missing \['sd'\]"):
        mc.as_distribution({"dist": "normal", "mean": 1.0}, "vary.mc")
    with pytest.raises(InvalidParameterError, match=r"vary\.mc: .*needs low <= high"):
        mc.as_distribution({"dist": "uniform", "low": 2, "high": 1}, "vary.mc")
    assert mc.as_distribution({"dist": "lognormal", "median": 2.0, "sigma": 0.1}) == \
        mc.lognormal(2.0, 0.1)  # fmt: skip


# -- 5. --frames goes through the package's one count rule ------------------------------------
@pytest.mark.parametrize(
    "text", ["5", "2", str(MAX_FRAMES), "4.0", "1e3", " 7 ", "-1", "0", "1", "2.5", "1e100",
             "inf", "nan", "many", "", str(MAX_FRAMES + 1), "10000000000"],
)  # fmt: skip
def test_frames_on_the_command_line_follow_the_count_rule(text: str) -> None:
    try:
        value: object = int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            value = text
    try:
        want = count("frames", value, lo=2, hi=MAX_FRAMES)
    except InvalidParameterError as e:
        with pytest.raises(argparse.ArgumentTypeError) as info:
            cli._frames(text)
        # The rule's words, and the text given.
        expected = str(e).split(": ", 1)[1].split(", not ")[0]
        assert str(info.value) == f"{expected}, got {text!r}"
        return
    assert cli._frames(text) == want


# -- 2. a controller rate drawn from a law is checked against the run's span -----------------
def _rate_study(law: object, calls: list[tuple[int, int]], n: int = 2, **kw: object) -> object:
    import gimbal_rs as g
    from gimbal_rs import control

    ctl = control.AttitudeController(kp=20.0, kd=0.5, rate=1000.0)
    return g.monte_carlo(g.GimbalParams.balanced(), n, motors=control.Motor(), controller=ctl,
                         vary={"controller.rate": law}, initial=mc.Initial(mode="given",
                         q=[0.0, 1.5, 0.0]), progress=lambda d, t: calls.append((d, t)),
                         **kw)  # fmt: skip


@pytest.mark.parametrize(
    ("law", "match"),
    [
        (mc.uniform(100.0, 1e8), r"its highest rate, 1e\+08 Hz, fails every sample that draws "
         r"it: invalid controller.rate = 100000000: gives more than 2e6 samples over t_span"),
        (mc.choice([500.0, 4e7]), r"its highest rate, 4e\+07 Hz"),
        (mc.fixed(1e9), r"its rate, 1e\+09 Hz, fails"),
        (mc.uniform(0.0, 1000.0), r"its lowest rate, 0 Hz, fails every sample that draws it: "
         r"invalid controller.rate = 0: must be a finite number of samples per second > 0"),
        (mc.triangular(-5.0, 500.0, 1000.0), r"its lowest rate, -5 Hz"),
        (mc.normal(1000.0, 10.0), r"the normal law is unbounded below, so some samples draw a "
         r"rate no run can hold: invalid controller.rate = .*> 0.*; bound the law"),
        (mc.lognormal(1000.0, 0.1), r"the lognormal law is unbounded above.*gives more than"),
        (mc.truncnormal(1000.0, 50.0, 500.0), r"the truncnormal law is unbounded above"),
    ],
)
def test_a_drawn_rate_no_run_can_hold_is_refused_before_any_sample(law, match) -> None:
    calls: list[tuple[int, int]] = []
    with pytest.raises(InvalidParameterError, match=r"^vary\.controller\.rate = .*" + match):
        _rate_study(law, calls, t_end=5.0)
    assert calls == []  # before any sample ran (they used to run, and fail one by one)


def test_a_drawn_rate_every_run_holds_runs() -> None:
    # The bounds are the core's: 2e6 samples over 0.05 s is 4e7 Hz.
    for law in (mc.uniform(500.0, 4e7), mc.truncnormal(1000.0, 50.0, 900.0, 1100.0),
                mc.normal(1000.0, 0.0), mc.lognormal(1000.0, 0.0)):  # fmt: skip
        r = _rate_study(law, [], n=1, t_end=1e-3)
        assert r.ok.all(), r["message"]  # type: ignore[attr-defined]
    with pytest.raises(InvalidParameterError, match="its highest rate, 4.00001e"):
        _rate_study(mc.uniform(500.0, 4.00001e7), [], t_end=0.05)


def test_a_study_file_refuses_a_drawn_rate_as_the_api_does() -> None:
    from gimbal_rs import montecarlo_cli
    from gimbal_rs.studies.schema import ScenarioError

    text = """name = "rates"
n = 4
[time]
t_end = 5.0
[motors]
torque_limit = 0.5
[controller]
kind = "attitude"
kp = 20.0
kd = 0.5
rate = 1000.0
[vary]
"controller.rate" = {dist = "uniform", low = 100, high = 1e8}
[[design]]
label = "a"
"""
    with pytest.raises(ScenarioError, match=r"^rates.toml: controller: vary\.controller\.rate = "
                       r"uniform\(low=100, high=1e\+08\): its highest rate"):  # fmt: skip
        montecarlo_cli.loads(text, "rates.toml")
    ok = montecarlo_cli.loads(text.replace("1e8", "1e5"), "rates.toml")
    assert ok.designs[0].vary["controller.rate"] == mc.uniform(100.0, 1e5)


# -- 6. Ctrl-C while gimbal-rs run writes its files keeps the finished simulations -------------
# The child wraps gimbal_rs.summary.write_data (the first file of a finished simulation): the
# wrapper touches READY and waits for GO, which the test creates only after it has sent the
# signal, so the signal always lands while the files are being written (no timing luck). The
# child takes SIGINT as an interactive shell's job does (a background job may inherit it
# ignored).
_WRITER_CHILD = r"""
import signal, sys, time
from pathlib import Path
signal.signal(signal.SIGINT, signal.default_int_handler)
ready, go, *argv = sys.argv[1:]
from gimbal_rs import summary
real = summary.write_data

def held(*a, **k):
    if not Path(ready).exists():
        Path(ready).write_text("writing")
        while not Path(go).exists():
            time.sleep(0.01)
    return real(*a, **k)

summary.write_data = held
from gimbal_rs import cli
sys.exit(cli.main(argv))
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_while_run_writes_its_files_keeps_what_finished(tmp_path, sig) -> None:
    import signal
    import subprocess
    import sys
    import time

    from gimbal_rs import scenario
    from gimbal_rs.studies.writing import slug

    signum = getattr(signal, sig)
    out, ready, go = tmp_path / "out", tmp_path / "ready", tmp_path / "go"
    args = ["run", "balance", "--t-end", "0.05", "-q", "--no-animation", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-c", _WRITER_CHILD, str(ready), str(go), *args],
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert ready.exists(), f"the child never wrote its files: {proc.poll()}"
        proc.send_signal(signum)
        go.write_text("go")
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signum, err
    assert "finishing the output folder first" in err
    assert ("interrupted" if sig == "SIGINT" else "terminated") in err
    # The folder is complete and consistent: every variant's data, the config, the summary
    # and the marker; no temporary folder is left.
    sc = scenario.load("balance")
    assert (out / "summary.md").is_file() and (out / ".gimbal-rs-out").is_file()
    assert (out / "balance" / "config.toml").is_file()
    data = {p.name for p in (out / "balance" / "data").iterdir()}
    ran = [v for v in sc.variants if v.expect != "singular"]
    assert ran and {f"{slug(v.label)}.npz" for v in ran} <= data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["go", "out", "ready"]
    # And what it wrote is what an uninterrupted run writes.
    again = tmp_path / "again"
    assert cli.main(args[:-1] + [str(again)]) == 0
    assert {p.relative_to(again) for p in again.rglob("*")} == \
        {p.relative_to(out) for p in out.rglob("*")}  # fmt: skip


# -- 3. an rtol below the integrator's floor is warned about, once per call --------------------
def _tolerance_entries() -> dict[str, object]:
    import gimbal_rs as g
    from gimbal_rs import montecarlo_cli, scenario

    p = g.GimbalParams.balanced()
    up = [0.0, 1.5, 0.0]
    study = scenario.builtin_text("balance").replace("rtol = 1e-8", "rtol = RTOL")
    assert "rtol = RTOL" in study
    mc_study = """name = "tol"
n = 2
[time]
t_end = 0.01
[solver]
rtol = RTOL
[[design]]
label = "a"
"""
    return {
        "simulate": lambda r: g.simulate(p, up, [0, 0, 0], (0.0, 0.01), rtol=r),
        "monte_carlo": lambda r: g.monte_carlo(p, 2, t_end=0.01, rtol=r),
        "run_batch": lambda r: g.run_batch(p, [up, up], t_end=0.01, rtol=r),
        "scenario file": lambda r: scenario.loads(study.replace("RTOL", repr(r)),
                                                  source="tol.toml"),
        "study file": lambda r: montecarlo_cli.loads(mc_study.replace("RTOL", repr(r)),
                                                     "tol.toml"),
    }


@pytest.mark.parametrize("entry", ["simulate", "monte_carlo", "run_batch", "scenario file",
                                   "study file"])  # fmt: skip
def test_an_rtol_below_the_floor_warns_with_the_value_given_and_used(entry: str) -> None:
    import warnings

    from gimbal_rs import _core
    from gimbal_rs.errors import GimbalWarning, ToleranceWarning

    call = _tolerance_entries()[entry]
    floor = _core.MIN_RTOL  # the core's, not restated
    for given in (1e-20, 5e-324, floor / 2):
        with pytest.warns(ToleranceWarning) as rec:
            call(given)  # type: ignore[operator]
        tol = [w for w in rec if issubclass(w.category, ToleranceWarning)]
        assert len(tol) == 1, [str(w.message) for w in tol]  # once per call
        assert issubclass(tol[0].category, GimbalWarning)
        text = str(tol[0].message)
        assert f"rtol = {given!r} is below {floor!r}" in text
        assert f"it runs with rtol = {floor!r}" in text
        assert tol[0].filename == __file__  # the user's call is named, not the package's
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        call(floor)  # type: ignore[operator]  # at the floor: as given, no warning
    with pytest.raises(InvalidParameterError, match="rtol"):
        call(0.0)  # type: ignore[operator]  # refused, as before (not raised to the floor)


# -- 4. rate_warning judges the sampled loop by the loop analysis's model ----------------------
def _rate_case(rate: float, delay: bool = False, ff: str = "gravity") -> tuple[object, ...]:
    import gimbal_rs as g
    from gimbal_rs import control

    p = g.GimbalParams.balanced()
    mot = control.Motor(viscous=0.0, coulomb=0.0)  # no friction: the rigid body rate_warning takes
    q = np.array([0.0, 1.2, 0.3])
    pid = control.JointPID(kp=20.0, kd=0.5, rate=rate, reference=list(q), delay=delay,
                           feedforward=ff)  # fmt: skip
    return p, mot, pid, q, control.control_spec(mot, pid), g.mass_matrix(p, q)


def test_the_rate_warning_samples_the_loop_by_the_loop_analysis_model(monkeypatch) -> None:
    from gimbal_rs import control
    from gimbal_rs.control import loop

    *_, spec, m = _rate_case(50.0)
    calls: list[float] = []
    real = loop._zoh

    def spy(a, b, dt):
        calls.append(dt)
        return real(a, b, dt)

    monkeypatch.setattr(loop, "_zoh", spy)
    assert control.rate_warning(spec, m, 1.2) is not None
    assert 1 / 50.0 in calls  # the hold is loop.py's
    # and so is what counts as unstable (its tolerance): a huge one accepts this loop.
    monkeypatch.setattr(loop, "STABILITY_TOL", 1e3)
    assert control.rate_warning(spec, m, 1.2) is None


@pytest.mark.parametrize("delay", [False, True])
def test_the_rate_warning_agrees_with_the_loop_analysis_where_their_loops_coincide(
    delay: bool,
) -> None:
    # The gravity feed-forward cancels the pose's gravity stiffness and the motors have no
    # friction: analyze's loop is the rigid body under the PD law, rate_warning's model.
    pytest.importorskip("control")
    from gimbal_rs import control

    *_, spec, m = _rate_case(50.0, delay)
    w = control.rate_warning(spec, m, 1.2)
    assert w is not None
    limit = float(str(w).split("stable from about ")[1].split(" Hz")[0])
    for rate, stable in ((0.98 * limit, False), (1.01 * limit, True), (50.0, False),
                         (10 * limit, True)):  # fmt: skip
        p, mot, pid, q, spec, m = _rate_case(rate, delay)
        assert control.analyze(p, mot, pid, q).stable is stable
        assert (control.rate_warning(spec, m, 1.2) is None) is stable


def test_a_loop_on_the_edge_of_stability_says_its_radius_is_beyond_one():
    # kd = 2e-309 leaves the sampled loop a hair outside the unit circle: the warning said
    # "|z| = 1 > 1" (found by the public-API fuzz).
    import gimbal_rs as g
    from gimbal_rs import control
    from gimbal_rs.control import _beyond_one
    from gimbal_rs.errors import ControlRateWarning

    assert _beyond_one(1.0 + 2.2e-16) == "1 + 2.2e-16 > 1" and _beyond_one(1.37) == "1.37 > 1"
    with pytest.warns(ControlRateWarning) as w:
        g.simulate(g.GimbalParams(), [0.0, 1.2, 0.0], [0.0] * 3, (0.0, 0.0),
                   motors=control.Motor(torque_limit=1.2),
                   controller=control.AttitudeController(kp=1.0, kd=2.225073858507203e-309,
                                                         target="follow", rate=1000.0))  # fmt: skip
    text = " ".join(str(x.message) for x in w)
    assert "|z| = 1 > 1" not in text and "> 1" in text
