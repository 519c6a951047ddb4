"""Campaign G's findings 2, 4, 5 and 11 (/work/campaign_g/FINDINGS.md), as classes:

* 2: a sampled controller's rate that no run of the study's length can hold is refused before any
  sample runs, by the core's own rule, in the API (monte_carlo, run_batch) and in a study file
  (``gimbal-rs check``), with the same message;
* 4: every data file a user names goes through the one bounded reader (``_files.csv_table``):
  a device, a FIFO, a folder or an empty file is a typed error, never a hang;
* 5: a constructor that stores numbers checks them where it is called (JointStop, Event);
* 11: a callable the package calls with a fixed signature (progress, an event function, a custom
  controller's law) is checked for that signature before any work starts.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control as C
from gimbal_rs import events
from gimbal_rs import montecarlo as mc
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.montecarlo_cli import load_config, loads
from gimbal_rs.studies.schema import ScenarioError

P = g.GimbalParams()
HEADER = "t,px,py,pz,roll,pitch,yaw\n"


# --- 2: the control rate of a study ------------------------------------------------------------

FAST = C.AttitudeController(rate=1e9, kp=20.0, kd=0.5)


@pytest.mark.parametrize("run", ["monte_carlo", "run_batch"])
def test_a_rate_no_run_can_hold_is_refused_before_any_sample(run: str) -> None:
    calls: list[tuple[int, int]] = []

    def progress(done: int, total: int) -> None:
        calls.append((done, total))

    with pytest.raises(InvalidParameterError, match=r"controller\.rate .* samples over t_span"):
        if run == "monte_carlo":
            g.monte_carlo(P, 3, t_end=0.01, motors=C.Motor(), controller=FAST, progress=progress)
        else:
            g.run_batch(P, [[0, 0.3, 0]], t_end=0.01, motors=C.Motor(), controller=FAST,
                        progress=progress)  # fmt: skip
    assert calls == []  # refused before the core ran a sample


def test_a_rate_the_run_can_hold_still_runs() -> None:
    ok = C.AttitudeController(rate=1000.0, kp=20.0, kd=0.5)
    r = g.monte_carlo(P, 2, t_end=0.01, motors=C.Motor(), controller=ok)
    assert list(r.table["status"]) == [0, 0]


def _study(rate: str, where: str = "top") -> str:
    ctl = f'kind = "attitude"\nkp = 20.0\nkd = 0.5\nrate = {rate}\n'
    top = f"[controller]\n{ctl}" if where == "top" else ""
    own = f"[design.controller]\n{ctl}" if where == "design" else ""
    return (
        'name = "rate"\nn = 2\n[time]\nt_end = 0.5\n[motors]\ntorque_limit = 1.0\n'
        f'{top}[[design]]\nlabel = "a"\n{own}'
    )


@pytest.mark.parametrize("where", ["top", "design"])
def test_a_study_file_with_a_rate_no_run_can_hold_is_refused_by_the_loader(where: str) -> None:
    key = "controller" if where == "top" else r"design\[0\]\.controller"
    with pytest.raises(ScenarioError, match=rf"{key}: .*controller\.rate .* samples over t_span"):
        loads(_study("1e9", where))
    assert loads(_study("1000.0", where)).designs[0].controller is not None


def test_gimbal_rs_check_refuses_the_rate_the_run_would(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(_study("1e9"), "utf-8")
    good = tmp_path / "good.toml"
    good.write_text(_study("1000.0"), "utf-8")
    cmd = [sys.executable, "-m", "gimbal_rs", "check"]
    r = subprocess.run([*cmd, str(bad)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "controller.rate" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([*cmd, str(good)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_the_shipped_studies_still_load() -> None:
    for name in ("mc_stabilised", "mc_balanced_vs_unbalanced"):
        assert load_config(name).designs


# --- 4: the recorded motion file goes through the bounded reader -------------------------------


def _file(name: str, text: str):
    def make(d: Path) -> Path:
        (d / name).write_text(text)
        return d / name

    return make


def _fifo(tmp_path: Path) -> Path:
    p = tmp_path / "fifo"
    os.mkfifo(p)
    return p


@pytest.mark.parametrize(
    ("make", "why"),
    [
        (lambda d: Path("/dev/zero"), "character device"),
        (lambda d: Path("/dev/null"), "character device"),
        (_fifo, "FIFO"),
        (lambda d: d, "folder"),
        (_file("empty.csv", ""), "at least 2 rows"),
        (_file("head.csv", HEADER), "at least 2 rows"),
        (_file("cols.csv", "t,px\n0,0\n1,0\n"), "no column 'py'"),
        (lambda d: d / "missing.csv", "No such file"),
        (_file("x.csv", HEADER + "0,0,0,0,0,0,0\n1,a,0,0,0,0,0\n"), "row 3, column 'px'"),
    ],
    ids=["dev_zero", "dev_null", "fifo", "folder", "empty", "header_only", "columns", "missing",
         "text_cell"],
)
def test_recorded_motion_reads_a_file_through_the_bounded_reader(tmp_path: Path, make, why) -> None:
    path = make(tmp_path)
    for arg in (path, str(path)):
        with pytest.raises(InvalidParameterError, match=rf"recorded motion: .*{why}"):
            mc.recorded_motion(arg)


def test_recorded_motion_refuses_a_file_over_the_data_limit(tmp_path: Path, monkeypatch) -> None:
    from gimbal_rs import _files

    p = tmp_path / "big.csv"
    p.write_text(HEADER + "0,0,0,0,0,0,0\n" * 200)
    monkeypatch.setattr(_files, "MAX_DATA_BYTES", 1000)
    with pytest.raises(InvalidParameterError, match="more than the 1000"):
        mc.recorded_motion(p)


def test_recorded_motion_of_a_good_file(tmp_path: Path) -> None:
    p = tmp_path / "ok.csv"
    p.write_text(HEADER + "# a comment\n0,0,0,0,0,0,0\n1,0.1,0,0,10,0,0\n")
    px, _, _, roll, _, _ = mc.recorded_motion(p, angle_unit="deg")
    table = np.array([[0, 0, 0, 0, 0, 0, 0], [1, 0.1, 0, 0, 10, 0, 0]], dtype=float)
    px2, _, _, roll2, _, _ = mc.recorded_motion(table, angle_unit="deg")
    assert px.spec() == px2.spec() and roll.spec() == roll2.spec()


# --- 5: numbers checked where they are given -------------------------------------------------


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("phi", float("inf"), True), r"JointStop\.lower = inf must be finite"),
        (("phi", 0.0, True), r"JointStop\.upper = True: expected a real number, not a bool"),
        (("phi", 0.0, 1.0, 10**400), r"JointStop\.restitution = .* must be finite"),
        (("phi", 0.0, 1.0, 1.5), r"JointStop\.restitution = 1\.5 must be in \(0, 1\]"),
        (("phi", 0.0, 1.0, 0.0), r"JointStop\.restitution = 0\.0 must be > 0"),
        (("phi", 1.0, 0.0), r"lower < upper"),
        (("phi", 0.0, float("nan")), r"JointStop\.upper = nan must be a number"),
        (("phi", "0", 1.0), r"JointStop\.lower = '0': expected a real number, not a string"),
        (("x", 0.0, 1.0), r"JointStop\.joint = 'x'"),
        ((7, 0.0, 1.0), r"JointStop\.joint = 7"),
        (("phi", np.array([0.0, 1.0]), 2.0), r"JointStop\.lower = .*not an array"),
    ],
)
def test_joint_stop_checks_its_numbers_at_construction(args: tuple, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        g.JointStop(*args)


def test_joint_stop_keeps_the_numbers_it_checked() -> None:
    s = g.JointStop("phi", np.float32(0.5), np.array(2), restitution=1)
    assert (s.lower, s.upper, s.restitution) == (0.5, 2.0, 1.0)
    assert all(type(x) is float for x in (s.lower, s.upper, s.restitution))
    r = g.simulate(P, [0, 1.0, 0], [0, 0, 0], (0, 0.01), joint_stops=s)
    assert r.status == 0


def test_event_checks_its_numbers_at_construction() -> None:
    with pytest.raises(InvalidParameterError, match=r"Event\.value = inf must be finite"):
        events.Event("coordinate", 1, math.inf)


# --- 11: callables checked for the signature they are called with ----------------------------


@pytest.mark.parametrize("bad", [lambda done: None, lambda a, b, c: None, "yes", 3])
def test_a_progress_callback_of_the_wrong_kind_is_refused_before_any_sample(bad) -> None:
    with pytest.raises(InvalidParameterError, match="progress"):
        g.monte_carlo(P, 3, t_end=0.01, progress=bad)
    with pytest.raises(InvalidParameterError, match="progress"):
        g.run_batch(P, [[0, 0.3, 0]], t_end=0.01, progress=bad)


@pytest.mark.parametrize(
    "good",
    [lambda done, total: None, lambda *a: None, lambda a, b, c=0: None, print, False, None],
)
def test_progress_callbacks_that_take_done_and_total_are_called(good, capsys) -> None:
    r = g.monte_carlo(P, 2, t_end=0.01, progress=good)
    assert len(r) == 2


def test_a_builtin_without_a_signature_is_taken_as_it_is() -> None:
    seen: list[object] = []

    class NoSignature:
        __signature__ = property(lambda self: (_ for _ in ()).throw(ValueError("none")))

        def __call__(self, *a: object) -> None:
            seen.append(a)

    g.monte_carlo(P, 2, t_end=0.01, progress=NoSignature())
    assert seen and all(len(a) == 2 for a in seen)


def test_an_event_function_of_the_wrong_arity_is_refused_before_the_run() -> None:
    with pytest.raises(InvalidParameterError, match=r"events\[0\] = .*g\(t, y\)"):
        g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.01), events=lambda t: 0.0)
    with pytest.raises(InvalidParameterError, match=r"events\[1\] = .*g\(t, y\)"):
        g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.01),
                   events=[lambda t, y: 1.0, lambda t, y, z: 1.0])  # fmt: skip
    r = g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.01), events=lambda t, y: 1.0)
    assert r.status == 0


def test_a_custom_controller_law_of_the_wrong_arity_is_refused_at_construction() -> None:
    with pytest.raises(InvalidParameterError, match=r"CustomController: func = .*func\(t, y\)"):
        C.CustomController(func=lambda t: [0, 0, 0], rate=1000.0)
    with pytest.raises(InvalidParameterError, match="expected a callable"):
        C.CustomController(func=5, rate=1000.0)  # type: ignore[arg-type]
    assert C.CustomController(func=lambda t, y: [0, 0, 0], rate=1000.0).rate == 1000.0


def test_a_scenario_file_with_a_rate_no_run_can_hold_is_refused_by_the_loader() -> None:
    from gimbal_rs import scenario

    text = scenario.builtin_text("stabilised")
    assert "rate = 1000.0" in text
    with pytest.raises(ScenarioError, match=r"cannot run: .*controller\.rate .* over t_span"):
        scenario.loads(text.replace("rate = 1000.0", "rate = 1e9"), source="fast.toml")
    assert scenario.loads(text, source="ok.toml").variants
