"""The designer's outputs of a scenario (``[designer]``): for every variant that runs, its
holding-torque map, the camera targets held under its base motion, and its natural frequencies;
the summary's section about them, and their data files."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import GimbalError
from .objects import DesignerSpec, HoldSpec, Scenario, Variant

if TYPE_CHECKING:  # the designer itself is imported where it runs
    from ..designer import Holding, HoldingMap, Modes

__all__ = ["DesignOutcome", "run_designer", "markdown", "write_data"]

_MOTORS = ("rho", "phi", "psi")


@dataclass(eq=False)
class DesignOutcome:
    """One variant's designer results.

    Attributes
    ----------
    variant : Variant
    holding_map : HoldingMap or None
    holds : list of (HoldSpec, Holding)
    modes : Modes or None
    """

    variant: Variant
    holding_map: HoldingMap | None = None
    holds: list[tuple[HoldSpec, Holding]] = field(default_factory=list)
    modes: Modes | None = None


def _hold(spec: HoldSpec, v: Variant, t: np.ndarray) -> Holding:
    from .. import designer as D

    if spec.orientation is not None:
        target = D.camera_orientation(*spec.orientation)
    else:
        target = np.asarray(spec.direction, dtype=np.float64)
    return D.holding(
        v.params, v.base, target, t, strategy=spec.strategy, rho=spec.rho, azimuth=spec.azimuth
    )


def run_designer(scenario: Scenario, variant: Variant) -> DesignOutcome:
    """The designer's outputs of ``scenario`` for ``variant``.

    Raises
    ------
    GimbalError
        A target that cannot be held, a singular pose; the message names scenario and variant.
    """
    from .. import designer as D

    spec: DesignerSpec | None = scenario.designer
    out = DesignOutcome(variant)
    if spec is None:
        return out
    where = f"scenario {scenario.name!r}, variant {variant.label!r}"
    t0, t1 = variant.t_span
    t = variant.t_eval if spec.n_out is None else np.linspace(t0, t1, spec.n_out)
    try:
        if spec.holding_map is not None:
            m = spec.holding_map
            # On a level handle: the hand's mean pose (its shake has zero mean).
            out.holding_map = D.holding_torque_map(
                variant.params, m.elevation, m.roll, heading=m.heading
            )
        for h in spec.holds:
            out.holds.append((h, _hold(h, variant, t)))
        if spec.modes:
            # About the rest pose on a level handle, found from the variant's start.
            out.modes = D.natural_frequencies(variant.params, guess=variant.q0[:3])
    except GimbalError as e:
        raise type(e)(f"{where}: designer: {e}") from None
    return out


def _f(x: float, digits: int = 3) -> str:
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    return f"{x:.{digits}g}"


def markdown(name: str, outcomes: list[DesignOutcome]) -> list[str]:
    """The summary's lines for one scenario's designer outputs ([] when there are none)."""
    if not outcomes or all(
        o.holding_map is None and not o.holds and o.modes is None for o in outcomes
    ):
        return []
    lines = [f"### {name}: the designer's numbers", ""]
    maps = [(o, hm) for o in outcomes if (hm := o.holding_map) is not None]
    if maps:
        m0 = maps[0][1]
        el, ro = np.degrees(m0.elevation), np.degrees(m0.roll)
        lines += [
            f"Static holding torque over the camera's workspace (elevation {el[0]:g}..{el[-1]:g} "
            f"deg x roll {ro[0]:g}..{ro[-1]:g} deg, heading {math.degrees(m0.heading):g} deg, "
            f"handle level and still): the largest |torque| per motor "
            f"([figure]({name}/holding_map.png)).",
            "",
            "| design | rho (N m) | phi (N m) | psi (N m) |",
            "| --- | --- | --- | --- |",
        ]
        for o, hm in maps:
            pk = hm.peak
            lines.append(f"| {o.variant.label} | " + " | ".join(_f(x) for x in pk) + " |")
        lines.append("")
    holds = [o for o in outcomes if o.holds]
    if holds:
        lines += [
            "Holding the camera on target under each design's base motion "
            f"([figure]({name}/holding.png)): per motor the peak and RMS torque, the peak rate "
            "and the peak mechanical power; the smallest lock index |sin φ| and pointing index "
            f"met along the way ([figure]({name}/indices.png)).",
            "",
            "| design | target | motor | peak torque (N m) | RMS torque (N m) | peak rate (deg/s) "
            "| peak power (W) | min lock index | min pointing index |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for o in holds:
            for spec, h in o.holds:
                for i, m in enumerate(_MOTORS):
                    first = i == 0
                    lines.append(
                        f"| {o.variant.label if first else ''} | {spec.label if first else ''} "
                        f"| {m} | {_f(h.peak_torque[i])} | {_f(h.rms_torque[i])} "
                        f"| {_f(math.degrees(h.peak_rate[i]), 4)} | {_f(h.peak_power[i])} "
                        f"| {_f(h.min_lock_index) if first else ''} "
                        f"| {_f(h.min_pointing_index) if first else ''} |"
                    )
        lines.append("")
    modes = [(o, md) for o in outcomes if (md := o.modes) is not None]
    if modes:
        lines += [
            "Natural frequencies of the unpowered gimbal about its rest pose on a level handle "
            "held still (motors off, joint damping only; the eigenvalues of the exact "
            "linearisation) "
            f"([figure]({name}/modes.png)).",
            "",
            "| design | rest pose (rho, phi, psi) deg | frequencies (Hz) (joint moving most) "
            "| damping ratios "
            "| neutral eigenvalues |",
            "| --- | --- | --- | --- | --- |",
        ]
        for o, md in modes:
            pose = ", ".join(f"{round(math.degrees(x), 1) + 0.0:.1f}" for x in md.q)
            fr = ", ".join(f"{_f(x)} ({j})" for x, j in zip(md.frequency, md.dominant, strict=True))
            fr = fr or "none"
            zeta = ", ".join(_f(x, 2) for x in md.damping_ratio) or "-"
            lines.append(f"| {o.variant.label} | {pose} | {fr} | {zeta} | {md.neutral} |")
        lines.append("")
    return lines


def write_data(outcome: DesignOutcome, stem: Path) -> list[Path]:
    """The outcome's arrays in ``stem.designer.npz`` (torque map, held trajectories, modes)."""
    arrays: dict[str, np.ndarray] = {}
    if outcome.holding_map is not None:
        m = outcome.holding_map
        arrays.update(
            map_elevation=m.elevation, map_roll=m.roll, map_q=m.q, map_tau=m.tau,
            map_flagged=m.flagged,
        )  # fmt: skip
    for i, (_, h) in enumerate(outcome.holds):
        for k in ("t", "q", "qd", "qdd", "tau", "power", "lock_index", "pointing_index"):
            arrays[f"hold{i}_{k}"] = getattr(h, k)
    if outcome.modes is not None:
        md = outcome.modes
        arrays.update(
            modes_q=md.q, modes_frequency=md.frequency, modes_damping_ratio=md.damping_ratio,
            modes_shape=md.shape, modes_A=md.A,
        )  # fmt: skip
    if not arrays:
        return []
    p = stem.with_name(stem.name + ".designer.npz")
    np.savez_compressed(p, **arrays)  # type: ignore[arg-type]
    return [p]
