"""Design-review figures of the designer's outputs (headless matplotlib, as :mod:`gimbal_rs.plot`):
the static holding-torque map of each design, the torques and rates each motor needs to hold the
camera on target under the hand's motion, and the natural frequencies against the band of the
hand's shake. Each function takes a list of :class:`gimbal_rs.studies.design.DesignOutcome` (one
per design) and returns a Figure, or None when none of them has that output."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from .errors import InvalidParameterError
from .plot import _colors, _new_figure
from .profiles import Scaled, Sine, Sum, SumOfSines

if TYPE_CHECKING:
    from .studies.design import DesignOutcome

__all__ = ["holding_map", "holding", "indices", "modes", "shake_band"]

_MOTORS = ("rho (motor 1)", "phi (motor 2)", "psi (motor 3)")


def _outcomes(outcomes: object, what: str) -> list[DesignOutcome]:
    """``outcomes`` as a list of DesignOutcome, or InvalidParameterError saying what was given
    (a designer result such as a HoldingMap is the most likely mistake)."""
    from .studies.design import DesignOutcome

    items = [outcomes] if isinstance(outcomes, DesignOutcome) else outcomes
    if isinstance(items, (str, bytes)) or not isinstance(items, (Sequence, np.ndarray)):
        raise InvalidParameterError(
            f"{what}: outcomes = {outcomes!r:.80}: expected a list of "
            "gimbal_rs.studies.design.DesignOutcome (one per design, as the design study makes)"
        )
    for i, o in enumerate(items):
        if not isinstance(o, DesignOutcome):
            raise InvalidParameterError(
                f"{what}: outcomes[{i}] is a {type(o).__name__}, not a DesignOutcome; wrap a "
                "designer result in DesignOutcome(variant, holding_map=..., holds=..., modes=...)"
            )
    return list(items)


def _suptitle(fig: Figure, title: str | None, what: str) -> None:
    fig.suptitle(f"{title}: {what}" if title else what[:1].upper() + what[1:], fontsize="medium")


def holding_map(
    outcomes: DesignOutcome | Sequence[DesignOutcome], *, title: str | None = None
) -> Figure | None:
    """Static holding torque (N m) of each motor over camera elevation x roll, one row per
    design, one shared colour scale per motor; gimbal lock marked."""
    rows = [(o, m) for o in _outcomes(outcomes, "holding_map") if (m := o.holding_map) is not None]
    if not rows:
        return None
    fig, axes = _new_figure(len(rows), 3, height=2.6, width=11.0, sharex=False)
    vmax = [max(float(np.max(np.abs(m.tau[..., k]))) for _, m in rows) or 1.0 for k in range(3)]
    # A torque a billionth of the map's largest is rounding (a balanced axis), shown as 0.
    floor = 1e-9 * max(float(np.max(np.abs(m.tau))) for _, m in rows)
    for i, (o, m) in enumerate(rows):
        ro, el = np.degrees(m.roll), np.degrees(m.elevation)
        for k in range(3):
            ax = axes[i, k]
            im = ax.pcolormesh(
                ro, el, m.tau[..., k], cmap="RdBu_r", vmin=-vmax[k], vmax=vmax[k], shading="nearest"
            )
            if np.any(m.flagged):
                ii, jj = np.nonzero(m.flagged)
                ax.plot(ro[jj], el[ii], "kx", ms=7, label="gimbal lock (phi = 0)")
            peak = float(np.max(np.abs(m.tau[..., k])))
            peak = 0.0 if peak <= floor else peak
            ax.set_title(f"{o.variant.label}: {_MOTORS[k]}\npeak {peak:.3g} N m", fontsize="small")
            ax.set_xlabel("camera roll (deg)")
            if k == 0:
                ax.set_ylabel("lens elevation (deg)")
            if i == len(rows) - 1:
                fig.colorbar(im, ax=axes[:, k], label="static torque (N m)", shrink=0.8)
    heading = math.degrees(rows[0][1].heading)
    _suptitle(
        fig, title, f"static holding torque per motor (handle level, lens heading {heading:g} deg)"
    )
    return fig


def holding(
    outcomes: DesignOutcome | Sequence[DesignOutcome], *, title: str | None = None
) -> Figure | None:
    """For each held target: the torque (N m) and rate (deg/s) of each motor over time, one line
    per design, the peaks in the legend."""
    designs = [o for o in _outcomes(outcomes, "holding") if o.holds]
    if not designs:
        return None
    labels = [h.label for h, _ in designs[0].holds]
    fig, axes = _new_figure(2 * len(labels), 3, height=1.8, width=12.0)
    colors = _colors(len(designs))
    for c, o in zip(colors, designs, strict=True):
        for j, (spec, h) in enumerate(o.holds):
            for k in range(3):
                ax_t, ax_r = axes[2 * j, k], axes[2 * j + 1, k]
                lab = o.variant.label
                ax_t.plot(h.t, h.tau[:, k], color=c, lw=0.9,
                          label=f"{lab}: peak {h.peak_torque[k]:.3g} N m")  # fmt: skip
                rate = np.degrees(h.qd[:, k])
                ax_r.plot(h.t, rate, color=c, lw=0.9,
                          label=f"{lab}: peak {np.max(np.abs(rate)):.4g} deg/s")  # fmt: skip
                ax_t.set_title(f"{spec.label}: {_MOTORS[k]}", fontsize="small")
                ax_t.set_ylabel("torque (N m)")
                ax_r.set_ylabel("rate (deg/s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", loc="upper right", frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    _suptitle(fig, title, "torque and rate each motor needs to hold the camera on target")
    return fig


def indices(
    outcomes: DesignOutcome | Sequence[DesignOutcome], *, title: str | None = None
) -> Figure | None:
    """For each held target: the lock index |sin phi| and the pointing index along the way (the
    same for every design: they depend on the kinematics alone, so the first design's are
    drawn), on a log scale: how close to the singular poses the work happens."""
    designs = [o for o in _outcomes(outcomes, "indices") if o.holds]
    if not designs:
        return None
    holds = designs[0].holds
    fig, axes = _new_figure(len(holds), 1, height=1.7, width=8.0)
    low = min(min(h.min_lock_index, h.min_pointing_index) for _, h in holds)
    bottom = max(min(0.01, 0.5 * low), 1e-6)
    for ax, (spec, h) in zip(axes[:, 0], holds, strict=True):
        ax.semilogy(h.t, np.maximum(h.lock_index, 1e-6), color="C3",
                    label=f"lock index |sin φ| (min {h.min_lock_index:.3g})")  # fmt: skip
        ax.semilogy(h.t, np.maximum(h.pointing_index, 1e-6), color="C0",
                    label=f"pointing index (min {h.min_pointing_index:.3g})")  # fmt: skip
        ax.set_title(spec.label, fontsize="small")
        ax.set_ylabel("index")
        ax.set_ylim(bottom, 1.5)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize="x-small", loc="lower left", frameon=False, ncols=2)
    axes[-1, 0].set_xlabel("time t (s)")
    _suptitle(fig, title, "distance from gimbal lock and from the pointing keyhole (0 = singular)")
    return fig


def shake_band(base: object) -> tuple[float, float] | None:
    """The range of frequencies (Hz) of the sine terms in a base's motion channels, or None."""
    freqs: list[float] = []

    def collect(p: object) -> None:
        if isinstance(p, Sine) and p.amplitude != 0:
            freqs.append(float(p.frequency))
        elif isinstance(p, SumOfSines):
            freqs.extend(float(f) for f, a in zip(p.frequencies, p.amplitudes, strict=True) if a)
        elif isinstance(p, Sum):
            for q in p.terms:
                collect(q)
        elif isinstance(p, Scaled) and p.factor != 0:
            collect(p.inner)

    for ch in getattr(base, "channels", {}).values():
        collect(ch)
    return (min(freqs), max(freqs)) if freqs else None


def modes(
    outcomes: DesignOutcome | Sequence[DesignOutcome], *, title: str | None = None
) -> Figure | None:
    """Natural frequencies (Hz) of each design's unpowered gimbal, with their damping ratios, over
    the band of the hand's shake."""
    rows = [(o, md) for o in _outcomes(outcomes, "modes") if (md := o.modes) is not None]
    if not rows:
        return None
    fig, axes = _new_figure(1, 1, height=0.6 + 0.5 * len(rows), width=8.0)
    ax = axes[0, 0]
    band = None
    for o, _ in rows:
        b = shake_band(o.variant.base)
        if b is not None:
            band = b if band is None else (min(band[0], b[0]), max(band[1], b[1]))
    if band is not None:
        ax.axvspan(*band, color="0.85", label=f"hand shake {band[0]:g}-{band[1]:g} Hz")
    for i, (c, (_, md)) in enumerate(zip(_colors(len(rows)), rows, strict=True)):
        ax.plot(md.frequency, np.full(md.frequency.size, i), "o", color=c, ms=8)
        for j, (f, z, w) in enumerate(zip(md.frequency, md.damping_ratio, md.dominant,
                                          strict=True)):  # fmt: skip
            ax.annotate(f"{f:.3g} Hz ({w}), ζ = {z:.2g}", (f, i), textcoords="offset points",
                        xytext=(6, 7 if j % 2 == 0 else -14), fontsize="x-small")  # fmt: skip
    ax.set_yticks(range(len(rows)), [o.variant.label for o, _ in rows])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xscale("log")
    ax.set_xlabel("natural frequency (Hz)")
    ax.grid(True, alpha=0.3, which="both")
    if band is not None:
        ax.legend(fontsize="small", loc="lower right", frameon=False)
    _suptitle(fig, title, "natural frequencies of the unpowered gimbal (handle level, at rest)")
    return fig
