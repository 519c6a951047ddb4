"""Campaign G's open findings on the core (items 6-10, 12 and 13 of campaign_g/FINDINGS.md):
statistics of a result with no successful sample, a text column's summary, a batch too large
for memory, the Motor's upper bounds (one rule, the core's), numbers in the core's messages,
and the dense solution's times (their type, and past the end of a failed run)."""

from __future__ import annotations

import dataclasses
import datetime
import math
import pickle
import re

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import _core
from gimbal_rs import control as C
from gimbal_rs.errors import (
    GimbalError,
    InvalidParameterError,
    NoSuccessError,
    ResourceError,
)

P = g.GimbalParams()


def _failed_batch() -> g.MonteCarloResult:
    """Two samples that both fail (one step allowed for a 10 ms run)."""
    return g.run_batch(P, [[0, 0.2, 0], [0, 0.3, 0]], t_end=0.01, max_steps=1)


# -- 6. percentiles of a result with no successful sample ---------------------------------------
@pytest.mark.parametrize("make", [lambda: g.monte_carlo(P, 0, t_end=0.01), _failed_batch],
                         ids=["no samples", "all failed"])  # fmt: skip
def test_percentiles_without_a_successful_sample_are_a_typed_error(make) -> None:
    r = make()
    assert not r.ok.any()
    for col in ("camera_jitter_rms", "nfev", "t_final"):
        why = f"no percentiles of '{col}': (none|the result has no)"
        with pytest.raises(NoSuccessError, match=why):
            r.percentiles(col)
    assert r.summary() == {}
    # Still a ValueError (what numpy's empty reductions gave) and a GimbalError.
    assert issubclass(NoSuccessError, ValueError) and issubclass(NoSuccessError, GimbalError)


def test_no_success_message_says_why_the_first_sample_failed() -> None:
    r = _failed_batch()
    with pytest.raises(NoSuccessError, match=r"2 failed, 0 not run; sample 0: .*max_steps"):
        r.percentiles("camera_jitter_rms")


def test_percentiles_of_a_successful_batch_are_finite_and_as_numpy_gives_them() -> None:
    r = g.run_batch(P, [[0, 0.2, 0], [0, 0.3, 0], [0, 0.4, 0]], t_end=0.01)
    v = r["camera_rate_rms"][r.ok]
    np.testing.assert_array_equal(r.percentiles("camera_rate_rms", (10, 50)),
                                  np.percentile(v, [10, 50]))  # fmt: skip


# -- 7. summary of a text column ----------------------------------------------------------------
def test_summary_of_a_text_column_names_it() -> None:
    r = g.run_batch(P, [[0, 0.2, 0]], t_end=0.01)
    for call in (lambda: r.summary(columns=["message"]), lambda: r.percentiles("message")):
        with pytest.raises(InvalidParameterError, match="column 'message' is not numeric"):
            call()
    with pytest.raises(g.UnknownNameError, match="no column 'nope'"):
        r.summary(columns=["nope"])
    assert set(r.summary(columns=["nfev"])) == {"nfev"}


# -- 10. a batch too large for memory --------------------------------------------------------
def test_a_batch_too_large_for_memory_is_a_gimbal_error_and_a_memory_error() -> None:
    with pytest.raises(ResourceError, match="chunk_size") as e:
        g.monte_carlo(P, 2**62, t_end=0.01)
    assert isinstance(e.value, MemoryError) and isinstance(e.value, GimbalError)
    assert "GB" in str(e.value) and not re.search(r"\d{12,}", str(e.value).split("samples")[1])


# -- 8. the Motor's upper bounds: one rule, the core's -----------------------------------------
@pytest.mark.parametrize("kw, field", [
    ({"armature": 1e300}, "armature"),
    ({"armature": 2e12}, "armature"),
    ({"armature": math.inf}, "armature"),
    ({"viscous": 1e300}, "viscous"),
    ({"coulomb": 1e308}, "coulomb"),
    ({"coulomb": 1e11}, "coulomb_width"),  # slope at rest 1e13 N m s/rad with width 0.01
    ({"coulomb": 1.0, "coulomb_width": 1e-300}, "coulomb_width"),
    ({"armature": -1.0}, "armature"),
    ({"torque_limit": 0.0}, "torque_limit"),
    ({"coulomb_width": 0.0}, "coulomb_width"),
    ({"kt": 0.0}, "kt"),
    ({"kt": 0.1, "resistance": -1.0}, "resistance"),
    ({"resistance": 1.0}, "resistance"),
])  # fmt: skip
def test_motor_refuses_numbers_the_model_cannot_hold(kw: dict, field: str) -> None:
    with pytest.raises(InvalidParameterError, match=rf"Motor\..*{field}") as e:
        C.Motor(**kw)
    # The same rule, the same words, where the core meets a motor in a run.
    fields = tuple(f.name for f in dataclasses.fields(C.Motor))  # the spec's order
    spec = tuple(kw.get(f, d) for f, d in zip(fields, C.Motor().spec(), strict=True))
    ctl = {"motors": [None, spec, None], "controller": None}
    fixed = g.FixedBase().spec()
    with pytest.raises(InvalidParameterError) as run:
        _core.simulate(P._flat, fixed, [0, 0.2, 0], [0, 0, 0], 0.0, 0.01, control=ctl)
    assert str(run.value).replace("motors[1].", "Motor.") == str(e.value)


def test_motor_within_the_bounds_runs_in_both_engines() -> None:
    m = C.Motor(armature=1e12, viscous=1e12, coulomb=1e10, torque_limit=1e300, kt=1e300,
                resistance=1e3)  # fmt: skip
    assert (m.armature, m.coulomb) == (1e12, 1e10)
    r = g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.001), motors=C.Motor(armature=1e-4,
                   coulomb=0.05), max_steps=100_000)  # fmt: skip
    assert r.status == 0
    b = g.run_batch(P, [[0, 0.2, 0]], t_end=0.001, motors=C.Motor(armature=1e-4, coulomb=0.05))
    assert b.ok.all()


def test_motor_types_are_still_checked_in_python() -> None:
    for bad in ("1", True, 1j, None, [1.0, 2.0]):
        with pytest.raises(InvalidParameterError, match="Motor: armature"):
            C.Motor(armature=bad)


# -- 9. every number in a core message as %g ----------------------------------------------------
_LONG = re.compile(r"\d{18,}")  # more digits than any float's shortest form has


def _message(call) -> str:
    try:
        r = call()
    except GimbalError as e:
        return str(e)
    if isinstance(r, g.MonteCarloResult):
        return " | ".join(r.failed.values())
    return str(r.message)


@pytest.mark.parametrize("call, has", [
    (lambda: g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.02), torques=[1e300, 0, 0],
                        max_steps=2000), r"t = \d\.\d+e-\d+ after max_steps = 2000"),
    (lambda: g.run_batch(P, [[0, 0.2, 0]], t_end=0.02, max_steps=2000,
                         motors=C.Motor(viscous=1e12)), r"t = \d(\.\d+)?e-\d+"),
    (lambda: g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.02), max_steps=2000,
                        motors=C.Motor(viscous=1e12)), r"t = \d(\.\d+)?e-\d+"),
    (lambda: g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.01),
                        joint_stops=[g.JointStop("phi", 1e-200, 2e-200)]),
     r"\[1e-200, 2e-200\]"),
])  # fmt: skip
def test_numbers_in_core_messages_are_short(call, has: str) -> None:
    text = _message(call)
    assert not _LONG.search(text), text
    assert "0.0000000" not in text, text
    assert re.search(has, text), text


# -- 13. the dense solution's times by the package's one rule -----------------------------------
@pytest.fixture(scope="module")
def run() -> g.SimulationResult:
    return g.simulate(P, [0, 0.3, 0], [0, 0, 0], (0, 0.05), dense_output=True)


@pytest.mark.parametrize("t", [["0.01"], "0.01", [True], True, np.bool_(True), np.array([True]),
                               1j, [1j], np.array([1j]), None, [None],
                               np.datetime64("2020-01-01"), [datetime.datetime(2020, 1, 1)],
                               [[0.01], [0.02, 0.03]]],
                         ids=repr)  # fmt: skip
def test_sol_refuses_what_is_not_a_time(run, t) -> None:
    with pytest.raises(InvalidParameterError, match=r"sol\(t\)"):
        run.sol(t)


def test_sol_takes_every_form_of_a_time(run) -> None:
    want = run.sol(0.01)
    for t in (np.float32(0.01), np.array(0.01), [np.float64(0.01)], (0.01,), np.array([0.01])):
        np.testing.assert_allclose(np.asarray(run.sol(t)).reshape(-1), want, rtol=1e-6)
    assert run.sol([1, 0]).shape == (6, 2)  # integers are times


# -- 12. past the end of a failed run, and overflowing extrapolations --------------------------
def test_sol_of_a_failed_run_refuses_times_past_its_failure() -> None:
    r = g.simulate(P, [0, 0.2, 0], [0, 0, 0], (0, 0.02), torques=[1e300, 0, 0],
                   dense_output=True, max_steps=2000)  # fmt: skip
    assert r.status == -1 and r.sol is not None
    end = r.sol.t_max
    for t in (0.01, [0.0, 0.01], np.array([0.01])):
        with pytest.raises(InvalidParameterError, match="past the end of a failed run"):
            r.sol(t)
    assert np.isfinite(r.sol(end)).all() and np.isfinite(r.sol(0.0)).all()
    # The verdict travels with the solution.
    back = pickle.loads(pickle.dumps(r.sol))
    with pytest.raises(InvalidParameterError, match="failed run"):
        back(0.01)
    assert "failed" in repr(r.sol)


def test_sol_never_answers_inf(run) -> None:
    for t in (1e300, -1e300, [0.01, 1e300]):
        with pytest.raises(InvalidParameterError, match="not finite"):
            run.sol(t)
    # Near the run it extrapolates, as scipy's does; a non-finite time is NaN, as documented.
    assert np.isfinite(run.sol(0.06)).all()
    with np.errstate(invalid="ignore"):
        assert np.isnan(run.sol(np.nan)).all()
