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

from ._files import output_path, writing
from .errors import InvalidParameterError
from .montecarlo import HEADLINE, METRICS, MonteCarloResult

__all__ = ["plot_distributions", "plot_comparison", "DEFAULT_COLUMNS"]

Column = str | tuple[str, str, float]

#: A statistic whose positive samples span more than this factor is drawn on a log axis.
LOG_SPAN = 100.0

#: (column, axis label, factor from the table's unit) shown by default: the jitter first.
DEFAULT_COLUMNS: tuple[tuple[str, str, float], ...] = tuple(
    (n, METRICS[n].axis_label, METRICS[n].factor) for n in HEADLINE
)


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
    """Histograms of each statistic for several designs (e.g. balanced vs unbalanced), with their
    5th, 50th and 95th percentiles marked; only successful samples are shown. A statistic whose
    positive samples span more than :data:`LOG_SPAN` is binned and drawn on a log axis.
    ``title`` (the study's name) goes before the figure's own title. Returns the figure (saved
    to ``path`` when given)."""
    cols = _columns(columns)
    if not isinstance(results, Mapping) or not results or not all(
        isinstance(r, MonteCarloResult) for r in results.values()
    ):
        raise InvalidParameterError(
            "results: expected a non-empty mapping of labels to MonteCarloResult"
        )
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or not 1 <= bins <= 1000:
        raise InvalidParameterError(f"bins = {bins!r}: expected a whole number 1 .. 1000")
    for r in results.values():
        for col, _, _ in cols:
            r.column(col)  # an unknown name says which there are
    ncol = 3 if len(cols) > 4 else 2
    nrow = -(-len(cols) // ncol)
    fig = Figure(figsize=(4.6 * ncol, 3.3 * nrow + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrow, ncol, squeeze=False)
    colors = [f"C{i}" for i in range(10)]
    for ax, (col, label, k) in zip(axes.flat, cols, strict=False):
        vals = {n: np.asarray(r[col], dtype=float)[r.ok] * k for n, r in results.items()}
        finite = np.concatenate([v[np.isfinite(v)] for v in vals.values()] or [np.zeros(1)])
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        # Designs decades apart (motors on against off) on a log axis, or one would be a spike.
        log = lo > 0.0 and hi > LOG_SPAN * lo
        if log:
            edges = np.geomspace(lo, hi, bins + 1)
            ax.set_xscale("log")
        else:
            edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
        for j, (name, v) in enumerate(vals.items()):
            c = colors[j % len(colors)]
            ax.hist(v, bins=edges, alpha=0.45, color=c, label=f"{name} (n={v.size})")
            for q, ls in zip(
                np.percentile(v, [5, 50, 95]) if v.size else [], (":", "-", ":"), strict=False
            ):
                ax.axvline(q, color=c, ls=ls, lw=1.2)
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
        title="lines: 5th, 50th (solid) and 95th percentiles",
        title_fontsize="x-small",
        frameon=False,
    )
    what = "distribution over samples" if len(results) == 1 else "designs side by side"
    fig.suptitle(f"{title}: {what}" if title else what[:1].upper() + what[1:])
    if path is not None:
        p = output_path(path, "plot_comparison")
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
