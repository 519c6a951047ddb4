"""Motor sizing from a population of hands (issue 25): per axis the p99 torque, the RMS current,
the I^2 R heating and the time saturated of each candidate motor under the Monte Carlo
disturbance model, and the smallest candidate that meets a budget.

Every candidate runs the same hands (:func:`gimbal_rs.monte_carlo`, one seed: common random
numbers), from the same start pose at rest, with the controller given; a candidate is the motor on
all three joints (its torque limit and rotor inertia change the run). The motor constant
``Km = kt / sqrt(R)`` (N m / sqrt(W)) is stated: the torque per square root of copper loss.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import array, count, real, short
from ..errors import GimbalWarning, InvalidParameterError
from ..montecarlo import DisturbanceModel, Initial, monte_carlo
from ..params import GimbalParams
from . import Controller, Motor
from .tune import START_POSE

__all__ = ["size_motors", "sizable", "SizingBudget", "MotorSizing", "SizingResult"]

_JOINTS = ("rho", "phi", "psi")


@dataclass(frozen=True)
class SizingBudget:
    """What a motor must meet on every axis: its p99 torque within ``torque_fraction`` of its
    torque limit, its p95 time saturated at most ``saturated`` % of the run, its I^2 R heating
    (from the population's RMS current) at most ``heating`` W."""

    torque_fraction: float = 0.8
    saturated: float = 0.0
    heating: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque_fraction", real(
            "SizingBudget: torque_fraction", self.torque_fraction, lo=0.0, strict=True))
        object.__setattr__(self, "saturated", real("SizingBudget: saturated", self.saturated,
                                                   lo=0.0))  # fmt: skip
        object.__setattr__(self, "heating", real("SizingBudget: heating", self.heating, lo=0.0,
                                                 finite=False))  # fmt: skip


@dataclass(frozen=True)
class MotorSizing:
    """One motor's figures per axis (rho, phi, psi) over the hands.

    torque_p99 : N m, p99 over hands of each run's peak torque.
    current_rms : A, the RMS over hands and time of the winding current (torque / kt).
    heating : W, ``R current_rms**2``.
    saturated : % of the run, p95 over hands of the time saturated.
    km : N m / sqrt(W), ``kt / sqrt(R)``.
    meets : every axis within the budget (and every run finished).
    warnings : the messages of the warnings its runs raised (recorded, not issued: an
        undersized candidate saturates by design).
    """

    motor: Motor
    torque_p99: tuple[float, float, float]
    current_rms: tuple[float, float, float]
    heating: tuple[float, float, float]
    saturated: tuple[float, float, float]
    km: float
    failed: int
    meets: bool
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class SizingResult:
    """The candidates' figures (in the order given), the chosen motor (the smallest torque
    limit among those that meet the budget; None: none does) and the budget."""

    rows: tuple[MotorSizing, ...]
    chosen: Motor | None
    budget: SizingBudget
    n: int
    seed: int

    def markdown(self) -> str:
        """One row per candidate and axis."""
        out = ["| motor | limit (N m) | kt (N m/A) | R (ohm) | Km (N m/sqrt W) | axis | "
               "p99 torque (N m) | RMS current (A) | I^2 R (W) | saturated p95 (%) | meets |",
               "|" + "---|" * 11]  # fmt: skip
        for k, r in enumerate(self.rows):
            m = r.motor
            mark = " (chosen)" if r.motor is self.chosen else ""
            for i, j in enumerate(_JOINTS):
                out.append(
                    f"| {k}{mark} | {m.torque_limit:.3g} | {m.kt:.3g} | {m.resistance:.3g} | "
                    f"{r.km:.3g} | {j} | {r.torque_p99[i]:.3g} | {r.current_rms[i]:.3g} | "
                    f"{r.heating[i]:.3g} | {r.saturated[i]:.3g} | {'yes' if r.meets else 'no'} |"
                )
        return "\n".join(out)


def sizable(what: str, m: object) -> Motor:
    """``m`` if it is a motor the sizing can size (its kt, a winding resistance > 0 and a
    torque limit), or InvalidParameterError naming it as ``what``."""
    if not isinstance(m, Motor):
        raise InvalidParameterError(f"size_motors: {what} = {short(m)}: expected a "
                                    "control.Motor")  # fmt: skip
    if m.kt is None or m.resistance is None or not m.resistance > 0:
        raise InvalidParameterError(
            f"size_motors: {what} needs its torque constant kt and a winding resistance > 0 "
            "(the current and the I^2 R heating come from them)"
        )
    if not math.isfinite(m.torque_limit):
        raise InvalidParameterError(
            f"size_motors: {what} has no torque limit; give the motor's torque_limit (N m)"
        )
    return m


def size_motors(
    params: GimbalParams,
    motors: Motor,
    controller: Controller,
    *,
    candidates: Sequence[Motor] = (),
    n: int = 200,
    seed: int = 0,
    hands: DisturbanceModel | None = None,
    budget: SizingBudget | None = None,
    q0: Sequence[float] = START_POSE,
    t_end: float = 2.0,
    threads: int | None = None,
) -> SizingResult:
    """Size the motors of ``params`` driven by ``controller``: the figures of ``motors`` (the
    design's own, listed first) and of every motor of ``candidates`` over ``n`` hands of
    ``hands`` (default the Monte Carlo default; ``seed``), each run ``t_end`` s from the pose
    ``q0`` (rad) at rest. Every motor needs ``kt`` and ``resistance``."""
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(f"size_motors: params must be a GimbalParams, got "
                                    f"{short(params)}")  # fmt: skip
    if not isinstance(candidates, Sequence) or isinstance(candidates, str):
        raise InvalidParameterError(f"size_motors: candidates = {short(candidates)}: give a "
                                    "sequence of control.Motor")  # fmt: skip
    allm = [motors, *candidates]
    for k, m in enumerate(allm):
        sizable("motors" if k == 0 else f"candidates[{k - 1}]", m)
    budget = SizingBudget() if budget is None else budget
    if not isinstance(budget, SizingBudget):
        raise InvalidParameterError(f"size_motors: budget = {short(budget)}: expected a "
                                    "control.SizingBudget")  # fmt: skip
    n = count("n", n, lo=1)
    start = array("q0", q0, shape=(3,), finite=True, expected="three angles (rho, phi, psi)")
    t_end = real("t_end", t_end, lo=0.0, strict=True)
    initial = Initial(mode="given", q=tuple(float(x) for x in start))  # type: ignore[arg-type]
    rows = []
    for m in allm:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GimbalWarning)
            r = monte_carlo(params, n, seed=seed, disturbance=hands, initial=initial,
                            damping=None, motors=m, controller=controller, t_end=t_end,
                            threads=threads)  # fmt: skip
        ok = r.ok
        assert m.kt is not None and m.resistance is not None
        tq, cur, heat, sat = [], [], [], []
        for j in _JOINTS:
            peak = np.where(ok, r[f"torque_peak_{j}"], math.inf)
            tq.append(float(np.percentile(peak, 99)))
            i_rms = math.sqrt(float(np.mean(np.square(r[f"torque_rms_{j}"][ok])))) / m.kt \
                if ok.any() else math.inf  # fmt: skip
            cur.append(i_rms)
            heat.append(m.resistance * i_rms**2)
            sat.append(100.0 * float(np.percentile(np.where(ok, r[f"saturated_time_{j}"],
                                                            t_end), 95)) / t_end)  # fmt: skip
        meets = bool(ok.all()) and all(
            tq[i] <= budget.torque_fraction * m.torque_limit and sat[i] <= budget.saturated
            and heat[i] <= budget.heating for i in range(3)
        )  # fmt: skip
        rows.append(MotorSizing(motor=m, torque_p99=(tq[0], tq[1], tq[2]),
                                current_rms=(cur[0], cur[1], cur[2]),
                                heating=(heat[0], heat[1], heat[2]),
                                saturated=(sat[0], sat[1], sat[2]),
                                km=m.kt / math.sqrt(m.resistance), failed=int((~ok).sum()),
                                meets=meets,
                                warnings=tuple(str(w.message) for w in caught)))  # fmt: skip
    fit = [r for r in rows[1:] if r.meets]
    chosen = min(fit, key=lambda r: (r.motor.torque_limit, r.motor.armature)).motor if fit \
        else None  # fmt: skip
    return SizingResult(rows=tuple(rows), chosen=chosen, budget=budget, n=n, seed=int(seed))
