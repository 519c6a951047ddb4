"""control.size_motors (issue 25): per-axis p99 torque, RMS current, I^2 R heating and time
saturated over the Monte Carlo hands, Km, and the smallest motor that meets the budget."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs.control.studies import MOTOR
from gimbal_rs.errors import GimbalWarning, InvalidParameterError
from gimbal_rs.montecarlo import Initial

P = g.GimbalParams.balanced()
CTRL = control.AttitudeController(kp=20.0, kd=0.5, target="follow", rate=1000.0,
                                  feedforward="gravity")  # fmt: skip
# largest first: the choice must not be the list's order
CANDIDATES = [replace(MOTOR, torque_limit=tl, kt=kt, resistance=r)
              for tl, kt, r in ((2.0, 0.4, 6.0), (0.8, 0.25, 7.0), (0.6, 0.2, 9.0),
                                (0.1, 0.1, 8.0))]  # fmt: skip
Q0 = (0.0, math.pi / 2, 0.0)


@pytest.fixture(scope="module")
def sized() -> control.SizingResult:
    return control.size_motors(P, MOTOR, CTRL, candidates=CANDIDATES, n=16, seed=5, t_end=1.0)


def test_the_figures_are_the_populations(sized: control.SizingResult) -> None:
    assert [r.motor for r in sized.rows] == [MOTOR, *CANDIDATES]
    # recomputed from the same Monte Carlo (the same seed: the same hands)
    for row in sized.rows:
        m = row.motor
        with warnings.catch_warnings():  # the undersized motor saturates
            warnings.simplefilter("ignore", GimbalWarning)
            mc = g.monte_carlo(P, 16, seed=5, initial=Initial(mode="given", q=Q0),
                               damping=None, motors=m, controller=CTRL, t_end=1.0)  # fmt: skip
        for i, j in enumerate(("rho", "phi", "psi")):
            i_rms = math.sqrt(float(np.mean(mc[f"torque_rms_{j}"] ** 2))) / m.kt
            assert row.current_rms[i] == pytest.approx(i_rms, rel=1e-12)
            assert row.heating[i] == pytest.approx(m.resistance * i_rms**2, rel=1e-12)
            assert row.torque_p99[i] == pytest.approx(
                float(np.percentile(mc[f"torque_peak_{j}"], 99)), rel=1e-12)
            assert row.torque_p99[i] <= m.torque_limit * (1 + 1e-12)
            assert 0.0 <= row.saturated[i] <= 100.0
        assert row.km == pytest.approx(m.kt / math.sqrt(m.resistance))


def test_the_smallest_motor_that_meets_the_budget(sized: control.SizingResult) -> None:
    meets = [r.meets for r in sized.rows]
    assert meets[0] and meets[1] and not meets[-1]  # 0.1 N m cannot hold the camera at 90 deg
    fit = [r.motor for r in sized.rows[1:] if r.meets]
    assert sized.chosen is not None and sized.chosen in fit
    assert sized.chosen.torque_limit == min(m.torque_limit for m in fit)
    small = sized.rows[-1]
    assert max(small.saturated) > 0 and small.warnings  # recorded, not issued
    b = sized.budget
    for r in sized.rows:
        ok = all(r.torque_p99[i] <= b.torque_fraction * r.motor.torque_limit
                 and r.saturated[i] <= b.saturated for i in range(3))  # fmt: skip
        assert r.meets == ok
    text = sized.markdown()
    assert "(chosen)" in text and "Km" in text and text.count("\n") == 2 + 3 * len(sized.rows) - 1


def test_a_heating_budget_rules_motors_out() -> None:
    r = control.size_motors(P, MOTOR, CTRL, candidates=CANDIDATES[:2], n=4, seed=5, t_end=0.5,
                            budget=control.SizingBudget(heating=1e-6))  # fmt: skip
    assert r.chosen is None and not any(x.meets for x in r.rows)


@pytest.mark.parametrize("kw, match", [
    ({"candidates": [control.Motor(torque_limit=1.0)]}, "kt"),
    ({"candidates": [control.Motor(kt=0.1, resistance=2.0)]}, "torque limit"),
    ({"candidates": ["big"]}, "Motor"),
    ({"candidates": "big"}, "sequence"),
    ({"budget": {"heating": 1.0}}, "SizingBudget"),
    ({"n": 0}, "n"),
    ({"q0": [0.0]}, "q0"),
    ({"t_end": -1.0}, "t_end"),
])  # fmt: skip
def test_bad_input_is_a_typed_error(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        control.size_motors(P, MOTOR, CTRL, **kw)


def test_bad_budget() -> None:
    with pytest.raises(InvalidParameterError, match="torque_fraction"):
        control.SizingBudget(torque_fraction=0.0)
    with pytest.raises(InvalidParameterError, match="saturated"):
        control.SizingBudget(saturated=float("nan"))
