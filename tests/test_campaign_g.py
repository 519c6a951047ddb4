"""Defect classes an independent hostile-input campaign found in the figures and the loop
analysis (issue 22's "Done when"): each call below ended in an untyped exception from numpy,
Pillow, matplotlib or scipy (or in work done for nothing) before its fix."""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, mcplot, plot
from gimbal_rs.errors import InvalidParameterError, OutputFileError, UnknownNameError

P = g.GimbalParams()


@pytest.fixture(scope="module")
def run() -> g.SimulationResult:
    return g.simulate(P, [0.0, 0.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.02))


@pytest.fixture(scope="module")
def batch() -> g.MonteCarloResult:
    return g.run_batch(P, [[0.0, 0.2, 0.0], [0.0, 0.3, 0.0]], t_end=0.01)


# -- figures: a run with no output times (numpy's "zero-size array to reduction") ---------------
@pytest.mark.parametrize("draw", [
    lambda r: plot.still(r, 0.0),
    lambda r: plot.stills(r, [0.0, 0.01]),
    lambda r: plot.animate(r, "unused.gif", frames=3, mp4=False),
])  # fmt: skip
def test_3d_figures_of_a_run_without_output_times_are_refused(draw: object) -> None:
    empty = g.simulate(P, [0.0, 0.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.02), t_eval=[])
    with pytest.raises(InvalidParameterError, match="no output times"):
        draw(empty)  # type: ignore[operator]


# -- files a figure cannot be written to: refused before any drawing, typed ---------------------
def test_animate_refuses_a_missing_folder_and_a_suffix_with_no_animation_writer(
    run: g.SimulationResult, tmp_path: Path
) -> None:
    # Before: FileNotFoundError / ValueError from Pillow, after every frame had been rendered.
    with pytest.raises(OutputFileError, match="does not exist"):
        plot.animate(run, tmp_path / "nodir" / "a.gif", frames=3, mp4=False)
    with pytest.raises(InvalidParameterError, match="'.txt'"):
        plot.animate(run, tmp_path / "a.txt", frames=3, mp4=False)
    with pytest.raises(InvalidParameterError, match="NUL|file name"):
        plot.animate(run, str(tmp_path / "a\0.gif"), frames=3, mp4=False)
    assert plot.animate(run, tmp_path / "a.gif", frames=3, mp4=False) == [tmp_path / "a.gif"]


def test_monte_carlo_figures_refuse_an_unwritable_path_before_drawing(
    batch: g.MonteCarloResult, tmp_path: Path
) -> None:
    # Before: matplotlib's ValueError "Format 'bogus' is not supported" and a
    # FileNotFoundError, each after the whole figure was drawn.
    with pytest.raises(InvalidParameterError, match="cannot write a '.bogus' file"):
        mcplot.plot_distributions(batch, path=tmp_path / "x.bogus")
    with pytest.raises(OutputFileError, match="does not exist"):
        mcplot.plot_comparison({"a": batch, "b": batch}, path=tmp_path / "nodir" / "x.png")
    with pytest.raises(InvalidParameterError, match="NUL"):
        mcplot.plot_distributions(batch, path=str(tmp_path / "x\0.png"))
    mcplot.plot_distributions(batch, path=tmp_path / "x.png")
    assert (tmp_path / "x.png").stat().st_size > 0


@pytest.mark.parametrize("column", ["message", ("message", "the message", 1.0)])
def test_a_histogram_of_a_text_column_is_refused(batch: g.MonteCarloResult, column: object) -> None:
    # Before: ValueError "could not convert string to float" from numpy.
    with pytest.raises(InvalidParameterError, match="not a numeric statistic"):
        mcplot.plot_distributions(batch, columns=[column])  # type: ignore[list-item]


# -- loop analysis: overflowing loops and unstable step responses -------------------------------
needs_control = pytest.mark.skipif(
    importlib.util.find_spec("control") is None, reason="python-control (the control extra)"
)


@needs_control
@pytest.mark.parametrize("motor, rate", [
    ({}, 1e-3),  # one control period of 1000 s: exp(A dt) overflows
    # (Motor refuses these two at construction now: the model's bounds, finding 8.)
    ({"viscous": 1e300}, 1000.0),
    ({"coulomb": 1e3, "coulomb_width": 1e-300}, 1000.0),  # slope at rest 1e303
])  # fmt: skip
def test_analyze_refuses_a_loop_that_overflows_double_precision(
    motor: dict[str, float], rate: float
) -> None:
    # Before: numpy's LinAlgError "Array must not contain infs or NaNs" (after scipy's
    # RuntimeWarning of an overflow in expm, itself an error under the tests' filters).
    pid = control.JointPID(kp=20.0, kd=0.5, rate=rate)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", g.GimbalWarning)  # the rate warning of a slow loop
        with pytest.raises(InvalidParameterError, match="overflow|slope at rest"):
            control.analyze(P, control.Motor(**motor), pid, [0.0, 0.0, 0.0])


@needs_control
@pytest.mark.parametrize("gains", [
    {"kp": -20.0, "kd": 0.5},  # positive feedback: python-control's IndexError
    {"kp": 20.0, "kd": 0.5, "delay": True},  # unstable through the delay
])  # fmt: skip
def test_step_of_an_unstable_loop_is_refused(gains: dict[str, object]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", g.GimbalWarning)  # the negative gain's warning
        pid = control.JointPID(**gains)  # type: ignore[arg-type]
        a = control.analyze(P, control.Motor(), pid, [0.0, 0.0, 0.0])
    assert not a.stable
    with pytest.raises(InvalidParameterError, match="unstable"):
        a.step()


@needs_control
def test_step_metrics_are_finite_or_none() -> None:
    """A metric the response does not reach in the simulated window is None, never NaN."""
    slow = control.analyze(P, control.Motor(armature=1e3), control.JointPID(kp=20.0, kd=0.5),
                           [0.0, 0.0, 0.0])  # fmt: skip
    m = slow.step()
    values = [*m.rise_time, *m.overshoot, *m.settling_time, *m.peak, *m.peak_time]
    assert all(v is None or np.isfinite(v) for v in values)
    assert None in m.settling_time  # before: NaN (it does not settle within 60 s)


# -- design-review figures given a designer result instead of a study's outcome ----------------
@pytest.mark.parametrize("name", ["holding_map", "holding", "indices", "modes"])
def test_design_figures_refuse_what_is_not_a_design_outcome(name: str) -> None:
    from gimbal_rs import designplot

    hmap = g.holding_torque_map(P, [0.0, 0.3], [0.0, 0.1])
    # Before: AttributeError "'HoldingMap' object has no attribute 'holding_map'" (or 'holds').
    with pytest.raises(InvalidParameterError, match="not a DesignOutcome"):
        getattr(designplot, name)([hmap])
    with pytest.raises(InvalidParameterError, match="expected a list"):
        getattr(designplot, name)(hmap)


# -- Monte Carlo helpers and the study data writers -------------------------------------------
def test_metrics_markdown_names_an_unknown_statistic_and_takes_one_name() -> None:
    # Before: a bare KeyError 'bogus', and a string iterated letter by letter (KeyError 'c').
    with pytest.raises(UnknownNameError, match="unknown statistic 'bogus'"):
        g.montecarlo.metrics_markdown(["bogus"])
    with pytest.raises(UnknownNameError, match="unknown statistic 5"):
        g.montecarlo.metrics_markdown([5])  # type: ignore[list-item]
    one = g.montecarlo.metrics_markdown("camera_jitter_rms")
    assert one == g.montecarlo.metrics_markdown(["camera_jitter_rms"])


def test_param_index_refuses_a_name_that_is_not_a_string() -> None:
    # Before: AttributeError "'int' object has no attribute 'replace'".
    with pytest.raises(InvalidParameterError, match="expected a string"):
        g.montecarlo.param_index(5)  # type: ignore[arg-type]


def test_study_data_of_a_run_without_output_times_and_unwritable_stems(tmp_path: Path) -> None:
    from gimbal_rs import summary

    empty = g.simulate(P, [0.0, 0.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.02), t_eval=[])
    assert summary.energy_drift(empty) == (0.0, 0.0)  # before: IndexError
    with pytest.raises(OutputFileError, match="write_data"):  # before: FileNotFoundError
        summary.write_data(empty, tmp_path / "nodir" / "run")
    with pytest.raises(InvalidParameterError, match="NUL"):  # before: ValueError
        summary.write_data(empty, str(tmp_path / "r\0un"))
    assert [p.name for p in summary.write_data(empty, tmp_path / "run")] == ["run.npz", "run.csv"]
