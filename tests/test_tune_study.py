"""The shipped tune study (`gimbal-rs run tune`) and a [tune] table in any study file (issue 25):
checked at load time by the tune file's own parser, run small, its figures, tables and data; and
the tune's speed-ups leave its result unchanged (batched attitude error, lanes)."""

from __future__ import annotations

import importlib
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import cli, control, scenario
from gimbal_rs.control.analysis import follow_error
from gimbal_rs.control.studies import MOTOR
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.scenario import ScenarioError

pytest.importorskip("cma")
pytest.importorskip("control")
tune_mod = importlib.import_module("gimbal_rs.control.tune")

SHIPPED = scenario.builtin_text("tune")


def _small(extra: str = "") -> str:
    """The shipped study at a test's size: 4 hands of 0.3 s, one generation of two."""
    text = SHIPPED.replace("n = 64\n", "n = 4\npopsize = 2\n").replace(
        "iterations = 12\n", "iterations = 1\n").replace("t_end = 1.0\n", "t_end = 0.3\n")
    return text.replace('name = "tune"', 'name = "tune_small"') + extra


def _file(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "study.toml"
    f.write_text(text)
    return f


def test_the_shipped_study_loads_with_its_tune(capsys: pytest.CaptureFixture[str]) -> None:
    sc = scenario.load("tune")
    assert sc.tune is not None
    assert sc.tune.labels == ("balanced", "nose-heavy 15 mm")  # both designs, file order
    o = sc.tune.options
    assert o["free"] == {"kp": (5.0, 400.0), "kd": (0.05, 10.0)}
    assert o["poses"] == [pytest.approx((0.0, math.radians(60), 0.0)),
                          pytest.approx((0.0, math.radians(120), 0.0))]  # fmt: skip
    assert len(sc.tune.candidates) == 3 and sc.tune.budget.torque_fraction == 0.8
    # the spread: each design's own, changed (a heavier camera; rotors of twice the inertia)
    for v in sc.variants:
        (p1, m1), (p2, m2) = sc.tune.spread[v.label]
        assert p1 == v.params.replace(mc=1.0) and m1 == v.motors
        assert p2 == v.params and m2 == [replace(m, armature=4e-6) for m in v.motors]
    assert cli.main(["check", "tune"]) == 0
    assert "tune: ok (2 variants)" in capsys.readouterr().out
    # the resolved config (radians) loads back to the same tune
    again = scenario.loads(scenario.to_toml(sc.resolved()), source="resolved.toml")
    assert again.tune is not None and again.tune.labels == sc.tune.labels
    assert again.tune.options == sc.tune.options
    assert again.tune.candidates == sc.tune.candidates and again.tune.budget == sc.tune.budget
    assert again.tune.spread == sc.tune.spread


def test_with_horizon_shortens_the_tune_too() -> None:
    sc = scenario.load("tune")
    short = sc.with_horizon(0.25)
    assert short.tune.options["t_end"] == 0.25 and sc.tune.options["t_end"] == 1.0
    assert sc.with_horizon(5.0).tune.options["t_end"] == 1.0  # never longer


def test_a_small_tune_study_writes_its_figures_tables_and_data(tmp_path: Path) -> None:
    sc = scenario.load(_file(tmp_path, _small())).with_horizon(0.2, frames=3)
    assert sc.tune.options["t_end"] == 0.2
    lines: list[str] = []
    scenario.run_study([sc], tmp_path / "out", progress=lines.append)
    d = tmp_path / "out" / "tune_small"
    for stem in ("balanced", "nose-heavy_15_mm"):
        for kind in ("bode", "nyquist"):
            assert (d / f"tune_{kind}_{stem}.png").stat().st_size > 10_000
        with np.load(d / "data" / f"{stem}.tune.npz") as data:  # closed: no ResourceWarning
            assert list(data["gain_names"]) == ["kp", "kd"]
            assert data["candidate_gains"].shape == (3, 2)  # the initial controller + 2
            assert list(data["fresh_labels"]) == ["tuned", "initial", "baseline"]
    assert (d / "tune_pareto.png").stat().st_size > 10_000
    text = (tmp_path / "out" / "summary.md").read_text()
    sec = text[text.index("## The tuned controllers"):]
    assert "#### balanced" in sec and "#### nose-heavy 15 mm" in sec
    assert sec.count("| tuned |") == 4  # the fresh-hands table and the loop's, per design
    assert sec.count("| initial |") == 4 and sec.count("| baseline |") == 2
    assert sec.count("Pareto front (tuning hands)") == 2
    assert sec.count("| p99 torque (N m) |") == 2  # the sizing table, 4 motors x 3 axes each
    assert sec.count("| 3 ") + sec.count("| 3 (chosen) ") == 6
    tunes = [ln for ln in lines if ln.startswith("[tune_small] tune of")]
    assert len(tunes) == 2 and "jitter p95" in tunes[0]
    # the study's config.toml holds the resolved [tune] table
    again = scenario.load(d / "config.toml")
    assert again.tune is not None and again.tune.options == sc.tune.options


@pytest.mark.parametrize("extra, key, match", [
    ("speed = 3\n", "tune.speed", "unknown key"),
    ("", "tune.n", "n = 0: expected an integer from 1"),
    ("", "tune.free", "not a number of AttitudeController"),
    ("", "tune.free", "0 < low < high"),
    ("variant = 'nope'\n", "tune.variant", "a variant label"),
    ("variant = ['balanced', 'balanced']\n", "tune.variant[1]", "each variant once"),
    ("", "tune.poses", r"poses\[0\] = \[0.0, 60.0\]: expected three angles"),
    ("", "tune.sizing.candidates[0]", "kt and a winding resistance"),
    ("", "tune.sizing.candidates[0].colour", "unknown key"),
    ("", "tune.sizing.torque_fraction", "torque_fraction"),
    ("", "tune.t_end", "t_end = -1"),
    ("", "tune.spread[0].params.mc", "expected a finite number > 0"),
    ("", "tune.spread[1].motor", "unknown key"),
    ("", "tune.spread[1].motors.armature", "expected a finite number >= 0"),
    ("", "tune.spread[0]", "what this design changes"),
    ("", "tune.spread[0].params.preset", "no preset"),
])  # fmt: skip
def test_a_bad_tune_table_is_refused_at_load_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, key: str, match: str
) -> None:
    text = _small()
    head, tail = text.split("[tune]\n", 1)
    body = extra + tail
    if key == "tune.n":
        body = body.replace("n = 4\n", "n = 0\n")
    elif key == "tune.free" and "AttitudeController" in match:
        body = body.replace("free = { kp", "free = { kq")
    elif key == "tune.free":
        body = body.replace("kd = [0.05, 10.0]", "kd = [10.0, 0.05]")
    elif key == "tune.poses":
        body = body.replace("poses = [[0.0, 60.0, 0.0]", "poses = [[0.0, 60.0]")
    elif key == "tune.sizing.candidates[0]":
        body = body.replace("resistance = 6.0\n", "")
    elif key.endswith("colour"):
        body = body.replace("kt = 0.15\n", "kt = 0.15\ncolour = 1\n")
    elif key == "tune.sizing.torque_fraction":
        body = body.replace("torque_fraction = 0.8", "torque_fraction = 0.0")
    elif key == "tune.t_end":
        body = body.replace("t_end = 0.3\n", "t_end = -1.0\n")
    elif key.startswith("tune.spread"):
        bad = {"tune.spread[0].params.mc": "{ params = { mc = -1.0 } }",
               "tune.spread[1].motor": "{ motor = { armature = 4e-6 } }",
               "tune.spread[1].motors.armature": "{ motors = { armature = 'x' } }",
               "tune.spread[0]": "{}",
               "tune.spread[0].params.preset": "{ params = { preset = 'default' } }"}[key]
        i = int(key[12])
        ok = ["{ params = { mc = 1.0 } }", "{ motors = { armature = 4e-6 } }"]
        items = [bad if j == i else x for j, x in enumerate(ok)]
        body = body.replace(f"spread = [{', '.join(ok)}]", f"spread = [{', '.join(items)}]")
    f = _file(tmp_path, head + "[tune]\n" + body)
    with pytest.raises(ScenarioError, match=match) as e:
        scenario.load(f)
    assert str(e.value).startswith(f"{f}: {key}")
    assert cli.main(["check", str(f)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"gimbal-rs check: error: {f}: {key}")


def test_a_tune_table_needs_a_tunable_variant_and_one_sizable_motor(tmp_path: Path) -> None:
    text = _small()
    for old, new, match in (
        ('[[variant]]\nlabel = "balanced"\n',
         '[[variant]]\nlabel = "balanced"\ncontroller = { kind = "none" }\n',
         r"tune \(variant 'balanced'\): tune: controller must be a control.AttitudeController"),
        ("[motors]\n", "[motors]\nrho = { kt = 0.2 }\n", "the same motor on every joint"),
        ("resistance = 8.0\n\n[controller]", "\n[controller]", "winding resistance"),
    ):  # fmt: skip
        body = text.replace(old, new, 1)
        if "kind = \"none\"" in new:
            body = body.replace("[tune]\n", "[tune]\nvariant = ['balanced']\n")
        with pytest.raises(ScenarioError, match=match):
            scenario.load(_file(tmp_path, body))
    # by default the tune takes every variant that holds or follows: none is an error
    none = text.replace('kind = "attitude"', 'kind = "none"')
    with pytest.raises(ScenarioError, match="no variant has an attitude controller"):
        scenario.load(_file(tmp_path, none))


def test_one_parser_for_the_tune_file_and_the_study_table(tmp_path: Path) -> None:
    # the same value refused by the same rule in a tune file, a study file and the API
    tune_file = tmp_path / "t.toml"
    tune_file.write_text("[tune]\nfree = { kp = [5, 400] }\niterations = 0\n")
    with pytest.raises(InvalidParameterError) as a:
        tune_mod.load_tune(tune_file)
    study = _file(tmp_path, _small().replace("iterations = 1\n", "iterations = 0\n"))
    with pytest.raises(ScenarioError) as b:
        scenario.load(study)
    with pytest.raises(InvalidParameterError) as c:
        control.tune(g.GimbalParams.balanced(), MOTOR, scenario.load("tune").variants[0].controller,
                     free={"kp": (5.0, 400.0)}, iterations=0)  # fmt: skip
    assert str(a.value) == f"{tune_file}: tune.iterations: {c.value}"
    assert str(b.value) == f"{study}: tune.iterations: {c.value}"


def test_a_tune_file_takes_the_spread_too(tmp_path: Path) -> None:
    f = tmp_path / "t.toml"
    f.write_text("[tune]\nscenario = 'tune'\nvariant = 'nose-heavy 15 mm'\n"
                 "free = { kp = [5, 400] }\nspread = [{ params = { mc = 0.9 }, "
                 "motors = { kt = 0.2 } }]\n")  # fmt: skip
    params, motors, _, kw = tune_mod.load_tune(f)
    ((p, m),) = kw["spread"]
    assert p == params.replace(mc=0.9) and m == [replace(x, kt=0.2) for x in motors]


def test_attitude_error_of_stacked_runs_is_each_run_s_alone() -> None:
    # the tune scores a whole batch at once: each run's error is what it is alone, bit for bit
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 201)
    bases = tune_mod.hands(g.DisturbanceModel.default(), 3, 2)
    q = np.array([0.0, math.pi / 2, 0.0]) + 0.05 * rng.standard_normal((3, len(t), 3)).cumsum(1)
    for c in (scenario.load("tune").variants[0].controller,
              control.AttitudeController(kp=1.0, kd=0.1, target="hold")):  # fmt: skip
        both = tune_mod.attitude_error_rms(c, bases, t, q)
        for i, b in enumerate(bases):
            assert both[i] == tune_mod.attitude_error_rms(c, [b], t, q[i:i + 1])[0]
    r_h = np.stack([b.pose(t)[1] for b in bases])
    r_c = r_h @ np.swapaxes(r_h[:, :1], -1, -2) @ r_h  # any rotations
    stacked = follow_error(t, r_h, r_c, 0.3)
    assert stacked.shape == (3, len(t))
    for i in range(3):
        np.testing.assert_array_equal(stacked[i], follow_error(t, r_h[i], r_c[i], 0.3))


def test_lanes_do_not_change_the_tune() -> None:
    # one lane of two threads, or two lanes of one: the same candidates, figures and result
    v = scenario.load("tune").variants[1]
    kw: dict[str, Any] = dict(free={"kp": (5.0, 400.0), "kd": (0.05, 10.0)}, n=6, t_end=0.3,
                              iterations=2, popsize=4, seed=5)  # fmt: skip
    one = control.tune(v.params, v.motors, v.controller, threads=1, **kw)
    two = control.tune(v.params, v.motors, v.controller, threads=2, **kw)
    assert [c.gains for c in one.candidates] == [c.gains for c in two.candidates]
    assert [c.figures for c in one.candidates] == [c.figures for c in two.candidates]
    assert one.fresh == two.fresh and one.gains == two.gains


def test_lanes_run_every_job_once_and_stop_on_an_error() -> None:
    from concurrent.futures import ThreadPoolExecutor

    seen: list[tuple[int, int | None]] = []
    with ThreadPoolExecutor(3) as pool:
        tune_mod._lanes(7, 4, pool, lambda i, per: seen.append((i, per)))
        assert sorted(i for i, _ in seen) == list(range(7))
        assert {per for _, per in seen} == {1}  # 4 lanes of one thread each
        seen.clear()
        tune_mod._lanes(1, 4, pool, lambda i, per: seen.append((i, per)))
        assert seen == [(0, None)]  # one lane: the scorer's own threads

        def boom(i: int, per: int | None) -> None:
            if i == 2:
                raise InvalidParameterError("job 2")
            seen.append((i, per))

        seen.clear()
        with pytest.raises(InvalidParameterError, match="job 2"):
            tune_mod._lanes(50, 2, pool, boom)
        assert len(seen) < 49


@pytest.mark.parametrize("module, extra", [("cma", "tune"), ("control", "control")])
def test_without_the_extras_the_study_runs_and_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, module: str, extra: str
) -> None:
    # a plain install (no cma, no python-control) runs the default study set, this one too:
    # its simulations and figures, and a summary that names the missing extra
    import sys

    monkeypatch.setitem(sys.modules, module, None)
    sc = scenario.load(_file(tmp_path, _small())).with_horizon(0.2, frames=3)
    lines: list[str] = []
    scenario.run_study([sc], tmp_path / "out", progress=lines.append)
    d = tmp_path / "out" / "tune_small"
    assert (d / "attitude_error.png").is_file() and (d / "animation.gif").is_file()
    assert not list(d.glob("tune_*.png")) and not list(d.glob("data/*.tune.npz"))
    text = (tmp_path / "out" / "summary.md").read_text()
    fix = f'pip install "gimbal_rs[{extra}]"'
    assert text.count("Not tuned: ") == 2 and fix in text
    skipped = [ln for ln in lines if "skipped" in ln]
    assert len(skipped) == 2 and fix in skipped[0]


def test_ctrl_c_during_a_study_s_tune_stops_the_study(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    # control.tune answers Ctrl-C with the best so far; gimbal-rs run stops, writing nothing
    real = tune_mod._Scorer.figures
    calls = {"n": 0}

    def figures(self: Any, *args: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(self, *args)

    monkeypatch.setattr(tune_mod._Scorer, "figures", figures)
    sc = scenario.load(_file(tmp_path, _small())).with_horizon(0.2, frames=3)
    with pytest.raises(KeyboardInterrupt):
        scenario.run_study([sc], tmp_path / "out", progress=None)
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_a_pose_beyond_a_full_turn_without_an_angle_unit_is_refused(tmp_path: Path) -> None:
    # as every angle of a scenario file: probably degrees
    f = tmp_path / "t.toml"
    f.write_text("[tune]\nfree = { kp = [5, 400] }\nposes = [[0.0, 90.0, 0.0]]\n")
    with pytest.raises(ScenarioError, match=r"tune.poses\[0\]\[1\]: 90 rad .* angle_unit"):
        tune_mod.load_tune(f)
    f.write_text('angle_unit = "rad"\n[tune]\nfree = { kp = [5, 400] }\n'
                 "poses = [[0.0, 90.0, 0.0]]\n")  # said: taken  # fmt: skip
    assert tune_mod.load_tune(f)[3]["poses"] == [(0.0, 90.0, 0.0)]
    study = _file(tmp_path, "[time]\nt_end = 0.2\nn_out = 21\n[initial]\nphi = 1.5\n"
                  "[motors]\ntorque_limit = 1.2\nkt = 0.3\nresistance = 8.0\n"
                  "[controller]\nkind = 'attitude'\ntarget = 'hold'\nkp = 20.0\nkd = 0.5\n"
                  "rate = 1000.0\nfeedforward = 'gravity'\n"
                  "[tune]\nfree = { kp = [5, 400] }\nposes = [[0.0, 60.0, 0.0]]\n")
    with pytest.raises(ScenarioError, match=r"tune.poses\[0\]\[1\]: 60 rad"):
        scenario.load(study)
