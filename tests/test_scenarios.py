"""Scenario files: every shipped one loads and runs; every kind of config error names its key."""

from __future__ import annotations

import math
import os
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from gimbal_rs import scenario
from gimbal_rs.errors import GimbalError, SingularMassMatrixError
from gimbal_rs.scenario import ScenarioError
from gimbal_rs.summary import energy_drift, oscillation

SHIPPED = scenario.BUILTIN_STUDY

MINIMAL = """
name = "mini"
[time]
t_end = 0.2
n_out = 21
"""


def test_the_default_study_is_every_shipped_scenario_and_the_readmes_list() -> None:
    # The files in the package, the set `gimbal-rs run` runs and the README's list all agree: a
    # scenario file added without joining the default study (or the README) fails here.
    shipped = {p.stem for p in resources.files("gimbal_rs").joinpath("scenarios").iterdir()
               if p.name.endswith(".toml")}  # fmt: skip
    assert shipped == set(scenario.BUILTIN_STUDY)
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    m = re.search(r"runs the \w+ shipped studies\s*\(([^)]*)\)", readme)
    assert m is not None, "the README lists the default study"
    listed = tuple(n.strip() for n in m.group(1).replace("\n", " ").split(","))
    assert listed == scenario.BUILTIN_STUDY
    assert scenario.builtin_names() == list(scenario.BUILTIN_STUDY)  # in the study's order


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_and_runs(name: str) -> None:
    sc = scenario.load(name).with_horizon(0.3)
    lines: list[str] = []
    sr = scenario.run_scenario(sc, progress=lines.append)
    assert sr.ok, [r.problem() for r in sr.runs]
    assert len(lines) == len(sc.variants)  # one progress line per variant
    for r in sr.completed():
        res = r.result
        assert res.t[-1] == pytest.approx(min(0.3, r.variant.t_span[1]))
        assert res.q.shape == (res.t.size, r.variant.base.n_coords)
        assert np.all(np.isfinite(res.y))


@pytest.mark.parametrize("name", SHIPPED)
def test_resolved_config_loads_back_to_the_same_runs(name: str) -> None:
    sc = scenario.load(name)
    again = scenario.loads(scenario.to_toml(sc.resolved()), source="resolved.toml")
    assert [v.label for v in again.variants] == [v.label for v in sc.variants]
    for a, b in zip(sc.variants, again.variants, strict=True):
        assert a.params == b.params
        assert a.base.spec() == b.base.spec()
        np.testing.assert_array_equal(a.q0, b.q0)
        np.testing.assert_array_equal(a.qd0, b.qd0)
        np.testing.assert_array_equal(a.t_eval, b.t_eval)
        assert a.solver == b.solver and a.expect == b.expect
    assert again.output == sc.output


def test_balance_point_mass_camera_is_singular_and_named() -> None:
    sc = scenario.load("balance").with_horizon(0.1)
    sr = scenario.run_scenario(sc, progress=None)
    (r,) = [r for r in sr.runs if r.variant.expect == "singular"]
    assert r.ok and isinstance(r.error, SingularMassMatrixError)
    assert r.error.coordinate == "psi"
    assert "psi" in str(r.error)
    balanced = next(r for r in sr.runs if r.variant.label == "balanced").result
    # The balanced camera's centre of mass sits at the fixed point O: it feels only its weight.
    mg = balanced.params.mc * balanced.params.g
    np.testing.assert_allclose(np.linalg.norm(balanced.F_cam, axis=1), mg, rtol=1e-6)


def test_release_period_grows_with_amplitude() -> None:
    sc = scenario.load("release")
    runs = {v.label: scenario.run_variant(v).result for v in sc.variants[:3]}
    osc = [oscillation(r.t, r.q[:, 1], "phi") for r in runs.values()]
    assert [math.degrees(o.amplitude) for o in osc] == pytest.approx([10, 45, 90], rel=0.02)
    periods = [o.period for o in osc]
    assert all(o.cycles >= 2 for o in osc)
    assert periods[0] < periods[1] < periods[2]
    for r in runs.values():  # undriven, undamped: energy conserved
        assert energy_drift(r)[1] < 1e-6


def test_oscillation_of_a_known_sine() -> None:
    t = np.linspace(0.0, 10.0, 5001)
    o = oscillation(t, 0.3 + 2.0 * np.sin(2 * np.pi * t / 1.25), "phi")
    assert o.amplitude == pytest.approx(2.0, rel=1e-5)
    assert o.centre == pytest.approx(0.3, abs=1e-5)
    assert o.period == pytest.approx(1.25, rel=1e-6)
    assert o.cycles == 6  # upward crossings at 1.25, 2.5, ..., 8.75 s


def test_minimal_file_defaults(tmp_path: Path) -> None:
    f = tmp_path / "mini.toml"
    f.write_text(MINIMAL)
    sc = scenario.load(f)
    (v,) = sc.variants
    assert v.label == "mini" and v.base.kind == "fixed" and v.t_eval.size == 21
    assert sc.output.animate is None


def test_angle_units_and_profiles() -> None:
    sc = scenario.loads(
        """
        angle_unit = "deg"
        [time]
        t_end = 1.0
        [base]
        mode = "prescribed"
        pitch = { kind = "sine", amplitude = 10.0, frequency = 1.0 }
        px = { kind = "sum", terms = [0.01, { kind = "smooth_step", t0 = 0, t1 = 1, v1 = 0.02 }] }
        [initial]
        phi = 90.0
        """
    )
    (v,) = sc.variants
    assert v.q0[1] == pytest.approx(math.pi / 2)
    t = np.array([0.25])
    assert v.base.pitch(t)[0] == pytest.approx(math.radians(10.0))
    assert v.base.px(np.array([1.0]))[0] == pytest.approx(0.03)


# -- errors ------------------------------------------------------------------------------------
BAD = [
    # (kind, TOML appended to MINIMAL or a whole file, substrings the message must contain)
    ("unknown key", "colour = 1", ["colour", "unknown key", "expected one of"]),
    ("unknown param", "[params]\nmass2 = 1.0", ["params.mass2", "unknown key", "m2, m3"]),
    ("unknown base key", '[base]\nmode = "prescribed"\ntheta = 0.1', ["base.theta", "pitch"]),
    ("unknown profile key",
     '[base]\nmode = "force"\nforce = { kind = "sine", amplitude = 1, frequency = 1, freq = 2 }',
     ["base.force.freq", "unknown key", "'frequency'"]),
    ("wrong type", '[params]\nm2 = "heavy"', ["params.m2", "expected a finite number", "'heavy'"]),
    ("boolean for number", "[params]\nmc = true", ["params.mc", "expected a finite number",
                                                   "boolean true"]),
    ("wrong length", "[params]\ncamera_offset = [0.0, 0.1]",
     ["params.camera_offset", "array of 3 numbers", "[0.0, 0.1]"]),
    ("wrong table", "params = 3", ["params", "expected a table", "int 3"]),
    ("unknown preset", '[params]\npreset = "wobbly"', ["params.preset", "'balanced'", "'wobbly'"]),
    ("unknown mode", '[base]\nmode = "flying"', ["base.mode", "'prescribed'", "'flying'"]),
    ("negative mass", "[params]\nm3 = -0.25", ["params.m3", ">= 0", "-0.25"]),
    ("zero camera mass", "[params]\nmc = 0", ["params.mc", "> 0", "int 0"]),
    ("negative damping", "[params]\ndamping = [0.0, -1.0, 0.0]", ["damping[1]", ">= 0", "-1.0"]),
    ("bad inertia", "[params]\nIc = [1.0, 1.0, 3.0]", ["params.Ic", "triangle inequality"]),
    ("asymmetric inertia", "[params]\nI2 = [[1, 2, 0], [0, 1, 0], [0, 0, 1]]",
     ["params.I2", "symmetric"]),
    ("x in fixed mode", "[initial]\nx = 0.1", ["initial.x", "base mode 'force'", "'fixed'"]),
    ("step for base motion", '[base]\nmode = "prescribed"\npz = { kind = "step", t0 = 0.1 }',
     ["base", "twice differentiable", "smooth_step"]),
    ("profile missing kind", '[base]\nmode = "force"\nforce = { amplitude = 1 }',
     ["base.force.kind", "missing"]),
    ("profile missing value", '[base]\nmode = "force"\nforce = { kind = "pulse", t0 = 0.1 }',
     ["base.force.width", "missing"]),
    ("bad profile value",
     '[base]\nmode = "force"\nforce = { kind = "smooth_step", t0 = 1, t1 = 0 }',
     ["base.force", "t1", "greater than t0"]),
    ("bad rtol", "[solver]\nrtol = -1.0", ["solver.rtol", "> 0", "-1"]),
    ("bad n_out", "n_out = 1", ["time.n_out", "integer >= 2", "int 1"]),
    ("dt and n_out", "dt = 0.01", ["time", "n_out or dt, not both"]),
    ("unknown plot", '[output]\nplots = ["angles", "spaghetti"]', ["output.plots[1]", "'lock'",
                                                                   "'spaghetti'"]),
    ("animate unknown label", '[output]\nanimate = "nope"', ["output.animate", "'mini'", "'nope'"]),
    ("stills outside span", "[output]\nanimate = true\nstills = [5.0]",
     ["output.stills[0]", "within [0, 0.2]", "5.0"]),
    ("variant without label", "[[variant]]\ninitial = { phi = 0.1 }", ["variant[0].label",
                                                                       "missing"]),
    ("duplicate label", '[[variant]]\nlabel = "a"\n[[variant]]\nlabel = "a"',
     ["variant[1].label", "unique"]),
    ("variant unknown key", '[[variant]]\nlabel = "a"\nparam = {}',
     ["variant[0].param", "unknown key", "'params'"]),
    ("variant bad value", '[[variant]]\nlabel = "a"\ninitial = { phi = "up" }',
     ["variant[0] ('a').initial.phi", "finite number", "'up'"]),
    ("expect", '[[variant]]\nlabel = "a"\nexpect = "fail"', ["expect", "'singular'", "'fail'"]),
    ("negative length", "[params]\nL1b = -0.1", ["params.L1b", ">= 0", "-0.1"]),
    ("inertia not PSD", "[params]\nIc = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]",
     ["params.Ic", "positive semi-definite"]),
    ("box inertia", "[params]\nIc = { box = [0.1, 0.07] }", ["params.Ic.box", "3 numbers"]),
    ("too many frames", "[output]\nframes = 1000000", ["output.frames", "<= 10000", "1000000"]),
    ("view without animation", "[output]\nview = [30, -60]", ["output.view", "output.animate"]),
    ("view not a pair", "[output]\nanimate = true\nview = [30]",
     ["output.view", "[elevation, azimuth]", "[30]"]),
    ("view elevation", "[output]\nanimate = true\nview = [120, 0]",
     ["output.view[0]", "within [-90, 90]", "120"]),
    ("view not finite", '[output]\nanimate = true\nview = [10, "north"]',
     ["output.view[1]", "finite number", "'north'"]),
    ("follow not a boolean", '[output]\nanimate = true\nfollow = "yes"', ["output.follow"]),
    ("max_steps past u64", "[solver]\nmax_steps = 9223372036854775807",
     ["solver.max_steps", "from 1 to 2**53"]),
]  # fmt: skip


def _with(extra: str) -> str:
    # Keys of [time] go into the [time] table; everything else after it.
    if extra.startswith(("n_out", "dt")):
        return MINIMAL.replace("n_out = 21", extra if extra.startswith("n_out") else
                               "n_out = 21\n" + extra)  # fmt: skip
    head, rest = (extra, "") if not extra.startswith("[") else ("", extra)
    return head + "\n" + MINIMAL + "\n" + rest


@pytest.mark.parametrize(("kind", "extra", "needles"), BAD, ids=[b[0] for b in BAD])
def test_config_error_names_file_key_expected_found(
    tmp_path: Path, kind: str, extra: str, needles: list[str]
) -> None:
    f = tmp_path / "bad_scenario.toml"
    f.write_text(_with(extra))
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert str(f) in msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


def test_missing_t_end(tmp_path: Path) -> None:
    f = tmp_path / "no_time.toml"
    f.write_text('name = "x"\n')
    with pytest.raises(ScenarioError, match=r"no_time\.toml: time\.t_end: missing"):
        scenario.load(f)


def test_t_end_before_start() -> None:
    with pytest.raises(ScenarioError, match=r"time\.t_end: expected a time greater than t_start"):
        scenario.loads("[time]\nt_start = 1.0\nt_end = 0.5", source="s.toml")
    with pytest.raises(ScenarioError, match=r"time\.t_end: expected a span .* finite"):
        scenario.loads("[time]\nt_start = -1e308\nt_end = 1e308", source="s.toml")


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    f = tmp_path / "broken.toml"
    f.write_text("[time\nt_end = 1")
    with pytest.raises(ScenarioError, match=r"broken\.toml: not valid TOML"):
        scenario.load(f)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        scenario.load(tmp_path / "absent.toml")
    with pytest.raises(ScenarioError, match=r"did you mean 'balance'"):
        scenario.load("balanse")


def test_scenario_error_is_a_gimbal_and_value_error() -> None:
    assert issubclass(ScenarioError, GimbalError) and issubclass(ScenarioError, ValueError)


# -- the study folder --------------------------------------------------------------------------
def _leftovers(parent: Path, name: str) -> list[str]:
    return [p.name for p in parent.iterdir() if p.name.startswith(f".{name}.")]


def test_failed_run_leaves_no_output_folder(tmp_path: Path) -> None:
    good = scenario.loads(MINIMAL, source="good.toml")
    bad = scenario.loads(
        MINIMAL.replace('"mini"', '"bad"')
        + '[[variant]]\nlabel = "not singular"\nexpect = "singular"\n',
        source="bad.toml",
    )
    out = tmp_path / "study"
    with pytest.raises(GimbalError, match=r"'not singular' was expected to raise"):
        scenario.run_study([good, bad], out, progress=None)
    assert not out.exists()
    assert _leftovers(tmp_path, "study") == []


def test_integration_failure_is_reported_and_nothing_written(tmp_path: Path) -> None:
    sc = scenario.loads(MINIMAL + "[solver]\nmax_steps = 2\n", source="tight.toml")
    out = tmp_path / "study"
    with pytest.raises(GimbalError, match="'mini'"):
        scenario.run_study([sc], out, progress=None)
    assert not out.exists() and _leftovers(tmp_path, "study") == []


def test_study_folder_replaces_only_its_own_kind(tmp_path: Path) -> None:
    sc = scenario.loads(MINIMAL + '[output]\nplots = ["angles"]\n', source="m.toml")
    out = tmp_path / "study"
    scenario.run_study([sc], out, progress=None)
    assert (out / "summary.md").exists() and (out / "mini" / "angles.png").exists()
    (out / "stale.txt").write_text("old")
    scenario.run_study([sc], out, progress=None)  # an earlier study folder is replaced
    assert not (out / "stale.txt").exists() and (out / "summary.md").exists()
    other = tmp_path / "precious"
    other.mkdir()
    (other / "thesis.tex").write_text("do not delete")
    with pytest.raises(GimbalError, match="not a gimbal-rs output folder"):
        scenario.run_study([sc], other, progress=None)
    assert os.listdir(other) == ["thesis.tex"]


# -- configuration traps -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ("[initial]\nphi = 30", "initial.phi"),
        ("[base]\ntheta = 45", "base.theta"),
        ('[base]\nmode = "prescribed"\npitch = { kind = "sine", amplitude = 10, frequency = 1 }',
         "base.pitch"),
    ],
)  # fmt: skip
def test_degrees_without_angle_unit_are_refused(tmp_path: Path, extra: str, key: str) -> None:
    f = tmp_path / "degrees.toml"
    f.write_text(MINIMAL + extra)
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert str(f) in msg and f"{key}:" in msg and "full turn" in msg
    assert 'angle_unit = "deg"' in msg
    # Saying the unit takes the numbers as written, in either unit.
    deg = scenario.loads('angle_unit = "deg"\n' + MINIMAL + extra)
    rad = scenario.loads('angle_unit = "rad"\n' + MINIMAL + extra)
    if key == "initial.phi":
        assert deg.variants[0].q0[1] == pytest.approx(math.radians(30))
        assert rad.variants[0].q0[1] == 30.0


def test_angles_within_a_turn_need_no_unit() -> None:
    (v,) = scenario.loads(MINIMAL + "[initial]\nphi = 6.0\nrho = -6.2").variants
    assert v.q0.tolist() == [-6.2, 6.0, 0.0]


SINGULAR = 'params = { preset = "default", L2a = 0.12, camera_offset = [0.0, 0.0, 0.10] }'


def test_a_variant_singular_at_its_start_fails_at_load(tmp_path: Path) -> None:
    f = tmp_path / "pointmass.toml"
    f.write_text(MINIMAL + f'[[variant]]\nlabel = "balanced point masses"\n{SINGULAR}\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert str(f) in msg and "variant[0] ('balanced point masses')" in msg
    assert "singular" in msg and "psi" in msg and 'expect = "singular"' in msg
    # Expected, it is a finding, and the file loads.
    ok = f.read_text().replace(SINGULAR, SINGULAR + '\nexpect = "singular"')
    assert scenario.loads(ok).variants[0].expect == "singular"


def test_joint_torques_reach_simulate() -> None:
    import gimbal_rs as g
    from gimbal_rs import profiles

    sc = scenario.loads(
        MINIMAL + '[torques]\nphi = { kind = "step", t0 = 0.05, v1 = 0.02 }\npsi = -0.01\n'
    )
    (v,) = sc.variants
    res = scenario.run_variant(v).result
    ref = g.simulate(v.params, v.q0, v.qd0, v.t_span, t_eval=v.t_eval,
                     torques=(0.0, profiles.step(0.05, 0.02), -0.01))  # fmt: skip
    np.testing.assert_array_equal(res.q, ref.q)
    free = g.simulate(v.params, v.q0, v.qd0, v.t_span, t_eval=v.t_eval)
    assert np.abs(res.q - free.q).max() > 1e-4  # the torques act
    again = scenario.loads(scenario.to_toml(sc.resolved()))
    np.testing.assert_array_equal(scenario.run_variant(again.variants[0]).result.q, res.q)


def test_torques_take_only_the_joint_angles() -> None:
    with pytest.raises(ScenarioError, match=r"torques\.x: unknown key.*rho, phi, psi"):
        scenario.loads(MINIMAL + "[torques]\nx = 1.0\n", source="t.toml")


def test_equilibrium_start_is_at_rest() -> None:
    import gimbal_rs as g

    text = MINIMAL + '[base]\ntheta = 0.2\n[initial]\nmode = "equilibrium"\n'
    text += "guess = [0, 0.3, -1.5]\n"
    sc = scenario.loads(text)
    (v,) = sc.variants
    q = g.equilibrium(v.params, v.base, guess=[0, 0.3, -1.5])
    np.testing.assert_allclose(v.q0, q, atol=0)
    assert v.qd0.tolist() == [0.0, 0.0, 0.0]
    res = scenario.run_variant(v).result
    assert np.abs(res.q - res.q[0]).max() < 1e-8  # held at rest by gravity alone
    assert np.abs(res.qdd).max() < 1e-6
    again = scenario.loads(scenario.to_toml(sc.resolved()))
    np.testing.assert_array_equal(again.variants[0].q0, v.q0)
    with pytest.raises(ScenarioError, match=r"initial\.phi_dot: unknown key.*only a guess"):
        scenario.loads(text + "phi_dot = 1.0\n", source="e.toml")
    with pytest.raises(ScenarioError, match=r"initial\.mode: .*force-driven"):
        scenario.loads(MINIMAL + '[base]\nmode = "force"\n[initial]\nmode = "equilibrium"\n')


def test_polynomial_profile() -> None:
    sc = scenario.loads(
        'angle_unit = "deg"\n' + MINIMAL + '[base]\nmode = "prescribed"\n'
        'yaw = { kind = "polynomial", coefficients = [1.0, 2.0, 3.0] }\n'
        'px = { kind = "polynomial", coefficients = [0.0, 0.01] }\n'
    )  # fmt: skip
    (v,) = sc.variants
    t = np.array([0.0, 0.1, 0.2])
    np.testing.assert_allclose(v.base.yaw(t), np.radians(1 + 2 * t + 3 * t**2), rtol=1e-15)
    np.testing.assert_allclose(v.base.px(t), 0.01 * t, rtol=1e-15)


def _write_hand_csv(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 0.3, 31)
    pitch = 2.0 * np.sin(2 * np.pi * 3 * t)  # deg
    pairs = zip(t.tolist(), pitch.tolist(), strict=True)
    rows = ["t,pitch,unused"] + [f"{a!r},{b!r},0" for a, b in pairs]
    (folder / "hand.csv").write_text("\n".join(rows) + "\n")
    return t, pitch


def test_spline_from_a_csv_file_beside_the_toml(tmp_path: Path, monkeypatch) -> None:
    from gimbal_rs import profiles

    d = tmp_path / "study"
    d.mkdir()
    t, pitch = _write_hand_csv(d)
    f = d / "hand.toml"
    f.write_text('angle_unit = "deg"\n' + MINIMAL + '[base]\nmode = "prescribed"\n'
                 'pitch = { kind = "spline", file = "hand.csv", column = "pitch" }\n')  # fmt: skip
    monkeypatch.chdir(tmp_path)  # the path is relative to the TOML file, not the current folder
    sc = scenario.load(f)
    (v,) = sc.variants
    tt = np.linspace(0.0, 0.3, 7)
    np.testing.assert_allclose(
        v.base.pitch(tt), profiles.spline(t, np.radians(pitch))(tt), rtol=1e-12, atol=1e-15
    )
    # The resolved config holds the table itself: it loads anywhere.
    again = scenario.loads(scenario.to_toml(sc.resolved()))
    np.testing.assert_allclose(again.variants[0].base.pitch(tt), v.base.pitch(tt), rtol=1e-15)


@pytest.mark.parametrize(
    ("spec", "needles"),
    [
        ('{ kind = "spline", file = "hand.csv", column = "roll" }',
         ["base.pitch.file", "no column 'roll'", "t, pitch, unused"]),
        ('{ kind = "spline", file = "absent.csv", column = "pitch" }',
         ["base.pitch.file", "cannot read the CSV file", "absent.csv"]),
        ('{ kind = "spline", file = "hand.csv" }', ["base.pitch.column", "missing"]),
        ('{ kind = "spline", file = "hand.csv", column = "pitch", t = [0, 1] }',
         ["base.pitch", "not both"]),
        ('{ kind = "spline" }', ["base.pitch.t", "file and column"]),
    ],
)  # fmt: skip
def test_csv_spline_errors(tmp_path: Path, spec: str, needles: list[str]) -> None:
    _write_hand_csv(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL + f'[base]\nmode = "prescribed"\npitch = {spec}\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert msg.startswith(str(f)), msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


def test_csv_spline_bad_cell_names_the_row(tmp_path: Path) -> None:
    (tmp_path / "hand.csv").write_text("t,pitch\n0,0\n0.1,oops\n0.2,0\n")
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL + '[base]\nmode = "prescribed"\n'
                 'pitch = { kind = "spline", file = "hand.csv", column = "pitch" }\n')  # fmt: skip
    with pytest.raises(ScenarioError, match=r"row 3, column 'pitch': expected a number.*'oops'"):
        scenario.load(f)


def test_a_python_function_points_to_from_function() -> None:
    with pytest.raises(ScenarioError, match=r"profiles\.from_function\(fn, t\)") as info:
        scenario.loads(MINIMAL + '[base]\nmode = "force"\nforce = { kind = "function" }\n',
                       source="f.toml")  # fmt: skip
    assert "base.force.kind" in str(info.value) and "kind = 'spline'" in str(info.value)


def test_deeply_nested_toml_is_a_scenario_error() -> None:
    # Far past Python's recursion limit inside the TOML parser ...
    deep = "x = " + "[" * 5000 + "]" * 5000 + "\n"
    with pytest.raises(ScenarioError, match=r"deep\.toml: .*nest more than 32 levels"):
        scenario.loads(deep, source="deep.toml")
    # ... and within it, but past the config's own limit (a profile sum of sums of sums ...).
    prof = "0.0"
    for _ in range(40):
        prof = f'{{ kind = "sum", terms = [{prof}] }}'
    with pytest.raises(ScenarioError, match=r"base\.force(\.terms\[0\])+.*nest more than"):
        scenario.loads(MINIMAL + f'[base]\nmode = "force"\nforce = {prof}\n')
    from gimbal_rs import montecarlo_cli

    with pytest.raises(ScenarioError, match="nest more than"):
        montecarlo_cli.loads(deep, source="deep.toml")


def test_scenario_and_study_files_are_told_apart() -> None:
    from gimbal_rs import montecarlo_cli

    with pytest.raises(ScenarioError, match=r"design: .*Monte Carlo study.*gimbal-rs montecarlo"):
        scenario.loads('[[design]]\nlabel = "a"\n', source="mc.toml")
    with pytest.raises(ScenarioError, match=r"variant: .*scenario file.*gimbal-rs run"):
        montecarlo_cli.loads(MINIMAL + '[[variant]]\nlabel = "a"\n', source="sc.toml")


def test_study_files_share_the_validator() -> None:
    # One validator: a Monte Carlo design's params are checked exactly as a scenario's are.
    from gimbal_rs import montecarlo_cli

    for text, needles in [
        ('[[design]]\nparams = { m2 = "heavy" }\n',
         ["mc.toml: design[0].params.m2: expected a finite number >= 0, found the string 'heavy'"]),
        ('[[design]]\nparams = { Ic = [1.0, 1.0, 3.0] }\n', ["design[0].params.Ic", "triangle"]),
        ('seed = -1\n[[design]]\n', ["mc.toml: seed: expected an integer >= 0", "int -1"]),
        ('[time]\nt_end = 0\n[[design]]\n', ["time.t_end: expected a finite number > 0"]),
        ('[initial]\nmode = "resting"\n[[design]]\n', ["initial.mode", "'equilibrium'"]),
        ('damping = -1\n[[design]]\n', ["damping: expected 'unpowered'", "int -1"]),
    ]:  # fmt: skip
        with pytest.raises(ScenarioError) as info:
            montecarlo_cli.loads(text, source="mc.toml")
        for n in needles:
            assert n in str(info.value), f"{n!r} not in {info.value}"


def test_output_view_and_follow_reach_the_animation_and_stills(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # [output] view and follow are given to plot.animate and plot.stills as written, survive
    # the resolved round trip, and default to the plot's own choice when absent.
    from gimbal_rs import plot

    seen: list[tuple[str, object, object]] = []
    real_animate, real_stills = plot.animate, plot.stills

    def animate(result, path, **kw):  # type: ignore[no-untyped-def]
        seen.append(("animate", kw["view"], kw["follow"]))
        return real_animate(result, path, **kw)

    def stills(result, times, **kw):  # type: ignore[no-untyped-def]
        seen.append(("stills", kw["view"], kw["follow"]))
        return real_stills(result, times, **kw)

    monkeypatch.setattr(plot, "animate", animate)
    monkeypatch.setattr(plot, "stills", stills)
    text = MINIMAL + "[output]\nanimate = true\nframes = 2\nstills = [0.1]\n"
    sc = scenario.loads(text + "view = [75, 15.5]\nfollow = false\n", source="v.toml")
    assert (sc.output.view, sc.output.follow) == ((75.0, 15.5), False)
    again = scenario.loads(scenario.to_toml(sc.resolved()), source="resolved.toml")
    assert (again.output.view, again.output.follow) == ((75.0, 15.5), False)
    scenario.run_study([sc], tmp_path / "v", progress=None)
    assert seen == [("animate", (75.0, 15.5), False), ("stills", (75.0, 15.5), False)]
    seen.clear()
    plain = scenario.loads(text, source="plain.toml")
    assert (plain.output.view, plain.output.follow) == (None, None)
    scenario.run_study([plain], tmp_path / "plain", progress=None)
    assert seen == [("animate", plot.VIEW, None), ("stills", plot.VIEW, None)]
