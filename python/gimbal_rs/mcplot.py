"""Plots of Monte Carlo results: distributions with percentiles, and designs side by side.

Labels and units come from :data:`gimbal_rs.montecarlo.METRICS` (angles in degrees); the figures
are not attached to pyplot (save them with ``fig.savefig(path)`` or pass ``path``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._files import writing
from .errors import InvalidParameterError
from .montecarlo import HEADLINE, METRICS, MonteCarloResult
from .plot import LINESTYLES, figure_path

__all__ = ["plot_distributions", "plot_comparison", "DEFAULT_COLUMNS", "MOTOR_COLUMNS"]

Column = str | tuple[str, str, float]

#: A statistic whose positive samples span more than this factor is drawn on a log axis.
LOG_SPAN = 100.0

#: (column, axis label, factor from the table's unit) shown by default: the jitter first.
DEFAULT_COLUMNS: tuple[tuple[str, str, float], ...] = tuple(
    (n, METRICS[n].axis_label, METRICS[n].factor) for n in HEADLINE
)

_JOINTS = ("rho", "phi", "psi")
#: The panels added to the default ones when a design's motors deliver torque: each motor's
#: RMS torque (the balance shows in some motors only) and the mean electrical power.
MOTOR_COLUMNS: tuple[tuple[str, str, float], ...] = tuple(
    (n, METRICS[n].axis_label, METRICS[n].factor)
    for n in (*(f"torque_rms_{j}" for j in _JOINTS), "power_mean")
)


def _powered(r: MonteCarloResult) -> bool:
    """Whether the result's motors deliver torque (the table's, not its metadata's, say)."""
    cols = [f"torque_rms_{j}" for j in _JOINTS]
    if not all(c in r.columns for c in cols):
        return False
    return bool(any(np.any(np.asarray(r[c], dtype=float)[r.ok] > 0.0) for c in cols))


def _columns(cols: Sequence[Column] | None) -> list[tuple[str, str, float]]:
    if cols is None:
        return list(DEFAULT_COLUMNS)
    if isinstance(cols, (str, bytes)) or not isinstance(cols, Sequence) or not cols:
        raise InvalidParameterError(
            f"columns = {cols!r}: expected a non-empty list of statistics' names "
            "(or (name, axis label, factor) tuples), or None for the headline ones"
        )
    out = []
    for c in cols:
        if isinstance(c, tuple) and len(c) == 3 and isinstance(c[0], str):
            out.append((c[0], str(c[1]), float(c[2])))
        elif isinstance(c, str):
            out.append((c, METRICS[c].axis_label, METRICS[c].factor) if c in METRICS else
                       (c, c, 1.0))  # fmt: skip
        else:
            raise InvalidParameterError(f"columns: {c!r} is not a statistic's name")
    return out


def plot_comparison(
    results: Mapping[str, MonteCarloResult],
    columns: Sequence[Column] | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = None,
    bins: int = 40,
) -> Figure:
    """Histograms of each statistic for several designs (e.g. balanced vs unbalanced), as
    outlines (each design its own colour and line style, :data:`gimbal_rs.plot.LINESTYLES`),
    with each design's
    5th to 95th percentile as a bar above them and its median as a dot; only successful samples
    are shown. A statistic whose positive samples span more than :data:`LOG_SPAN` is binned and
    drawn on a log axis. By default (``columns=None``) the :data:`DEFAULT_COLUMNS`, and, when a
    design's motors deliver torque, each motor's RMS torque and the mean electrical power
    (:data:`MOTOR_COLUMNS`, of the designs whose motors do). ``title`` (the study's name) goes
    before the figure's own title. Returns the figure (saved to ``path`` when given)."""
    cols = _columns(columns)
    if not isinstance(results, Mapping) or not results or not all(
        isinstance(r, MonteCarloResult) for r in results.values()
    ):
        raise InvalidParameterError(
            "results: expected a non-empty mapping of labels to MonteCarloResult"
        )
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or not 1 <= bins <= 1000:
        raise InvalidParameterError(f"bins = {bins!r}: expected a whole number 1 .. 1000")
    p = None if path is None else figure_path(path, "plot_comparison")
    for r in results.values():
        for col, _, _ in cols:
            if r.column(col).dtype.kind not in "biuf":  # an unknown name says which there are
                numeric = [c for c in r.columns if r.column(c).dtype.kind in "biuf"]
                raise InvalidParameterError(
                    f"columns: {col!r} is not a numeric statistic; a histogram needs one of "
                    + ", ".join(numeric)
                )
    powered = {n for n, r in results.items() if _powered(r)}
    if columns is None and powered:
        cols += MOTOR_COLUMNS
    ncol = 3 if len(cols) > 4 else 2
    nrow = -(-len(cols) // ncol)
    fig = Figure(figsize=(4.6 * ncol, 3.3 * nrow + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrow, ncol, squeeze=False)
    colors = [f"C{i}" for i in range(10)]
    style = {n: (colors[j % len(colors)], LINESTYLES[j % len(LINESTYLES)])
             for j, n in enumerate(results)}  # fmt: skip
    for ax, (col, label, k) in zip(axes.flat, cols, strict=False):
        shown = [n for n in results if n in powered or (col, label, k) not in MOTOR_COLUMNS]
        vals = {n: np.asarray(results[n][col], dtype=float)[results[n].ok] * k for n in shown}
        finite = np.concatenate([v[np.isfinite(v)] for v in vals.values()] or [np.zeros(1)])
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        # Designs decades apart (motors on against off) on a log axis, or one would be a spike.
        log = lo > 0.0 and hi > LOG_SPAN * lo
        if log:
            edges = np.geomspace(lo, hi, bins + 1)
            ax.set_xscale("log")
        else:
            edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
            ax.locator_params(axis="x", nbins=5)  # long tick labels (0.2475) must not collide
        for name, v in vals.items():
            c, ls = style[name]
            ax.hist(v, bins=edges, histtype="step", lw=1.5, color=c, ls=ls,
                    label=f"{name} (n={v.size})")  # fmt: skip
        top = ax.get_ylim()[1]
        for j, (name, v) in enumerate(vals.items()):
            if not v.size:
                continue
            c, ls = style[name]
            p5, p50, p95 = np.percentile(v, [5, 50, 95])
            y = top * (1.05 + 0.07 * j)
            ax.plot([p5, p95], [y, y], color=c, ls=ls, lw=1.5, label="_percentiles")
            ax.plot([p50], [y], color=c, marker="o", ms=4, ls="none", label="_median")
        ax.set_ylim(0.0, top * (1.08 + 0.07 * len(vals)))
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(cols) :]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncols=min(len(labels), 3),
        fontsize="small",
        title="bars above the histograms: 5th to 95th percentile, dot: median",
        title_fontsize="x-small",
        frameon=False,
    )
    what = "distribution over samples" if len(results) == 1 else "designs side by side"
    fig.suptitle(f"{title}: {what}" if title else what[:1].upper() + what[1:])
    if p is not None:
        with writing(p, "plot_comparison"):
            fig.savefig(p, dpi=110)
    return fig


def plot_distributions(
    result: MonteCarloResult,
    columns: Sequence[Column] | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = None,
    bins: int = 40,
) -> Figure:
    """Histograms with percentiles of one result's statistics."""
    if not isinstance(result, MonteCarloResult):
        raise InvalidParameterError(f"result = {result!r:.80}: expected a MonteCarloResult")
    name = str(result.meta.get("label", "samples"))
    return plot_comparison({name: result}, columns, path=path, title=title, bins=bins)
