"""Running a scenario's variants through :func:`gimbal_rs.simulate`, keeping each outcome (a
result, or the error it raised) and reporting one progress line per variant."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ..errors import GimbalError, SingularMassMatrixError
from .objects import Scenario, Variant

if TYPE_CHECKING:
    from ..simulate import SimulationResult
    from .design import DesignOutcome
    from .tuning import TuneOutcome

__all__ = ["VariantRun", "ScenarioRun", "run_variant", "run_scenario", "stderr_progress"]


@dataclass(eq=False)
class VariantRun:
    """The outcome of one variant: a result, or the error it raised.

    Attributes
    ----------
    variant : Variant
    result : object or None
        The :func:`gimbal_rs.simulate` result (None when the run raised).
    error : GimbalError or None
        The error raised (expected when ``variant.expect == "singular"``).
    wall_time : float
        Seconds spent in ``simulate``.
    """

    variant: Variant
    result: SimulationResult | None = None
    error: GimbalError | None = None
    wall_time: float = 0.0

    @property
    def ok(self) -> bool:
        """True when the outcome is the expected one."""
        if self.variant.expect == "singular":
            return isinstance(self.error, SingularMassMatrixError)
        return self.error is None and self.result is not None and bool(self.result.success)

    def problem(self) -> str:
        """Why the outcome is not the expected one ('' when it is)."""
        if self.ok:
            return ""
        v = self.variant
        if v.expect == "singular":
            if self.error is None:
                return (
                    f"variant {v.label!r} was expected to raise SingularMassMatrixError but it ran"
                )
            return f"variant {v.label!r} raised {type(self.error).__name__}: {self.error}"
        if self.error is not None:
            return f"variant {v.label!r} failed: {type(self.error).__name__}: {self.error}"
        msg = getattr(self.result, "message", "")
        return f"variant {v.label!r}: the integrator failed: {msg}"


@dataclass(eq=False)
class ScenarioRun:
    """All variant runs of one scenario, and the designer's outputs of the variants that ran
    (``design``, one :class:`~gimbal_rs.studies.design.DesignOutcome` per such variant, when the
    scenario has a ``[designer]`` table), and its tunes (``tune``, one
    :class:`~gimbal_rs.studies.tuning.TuneOutcome` per variant its ``[tune]`` table names)."""

    scenario: Scenario
    runs: list[VariantRun] = field(default_factory=list)
    design: list[DesignOutcome] = field(default_factory=list)
    tune: list[TuneOutcome] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.runs)

    def completed(self) -> list[VariantRun]:
        """The runs that produced a result."""
        return [r for r in self.runs if r.result is not None]


def run_variant(variant: Variant) -> VariantRun:
    """Run one variant through :func:`gimbal_rs.simulate`; a GimbalError is caught and kept."""
    from ..simulate import simulate

    t0 = time.perf_counter()
    try:
        res = simulate(
            variant.params, variant.q0, variant.qd0, variant.t_span, **variant.simulate_kwargs()
        )
    except GimbalError as e:
        return VariantRun(variant, None, e, time.perf_counter() - t0)
    return VariantRun(variant, res, None, time.perf_counter() - t0)


def stderr_progress(msg: str) -> None:
    """The default progress sink: one line on stderr."""
    print(msg, file=sys.stderr, flush=True)


def run_scenario(
    scenario: Scenario, progress: Callable[[str], None] | None = stderr_progress
) -> ScenarioRun:
    """Run every variant of ``scenario``, reporting one line per variant to ``progress``."""
    out = ScenarioRun(scenario)
    n = len(scenario.variants)
    for i, v in enumerate(scenario.variants, 1):
        r = run_variant(v)
        out.runs.append(r)
        if progress is not None:
            progress(f"[{scenario.name} {i}/{n}] {v.label}: {_outcome(r)}")
    if scenario.designer is not None and out.ok:
        from .design import run_designer

        # One progress line per variant stays the rule: the designer's share is quick.
        out.design = [run_designer(scenario, r.variant) for r in out.completed()]
    if scenario.tune is not None and out.ok:
        from .tuning import run_tune

        # (the tunes' lines come with their figures: one progress line per variant here)
        out.tune = [run_tune(scenario, v) for v in scenario.variants
                    if v.label in scenario.tune.labels]  # fmt: skip
    return out


def _outcome(r: VariantRun) -> str:
    if r.result is not None:
        res = r.result
        tail = (
            f"t = {res.t[0]:g}..{res.t[-1]:g} s, {res.n_accepted} steps "
            f"({res.n_rejected} rejected), {res.nfev} evaluations, {r.wall_time * 1e3:.0f} ms"
        )
        return tail + (f"  FAILED: {r.problem()}" if not r.ok else "")
    if r.ok:
        return f"singular as expected ({type(r.error).__name__})"
    return f"FAILED: {r.problem()}"
