"""Plots of Monte Carlo results: distributions with percentiles, and designs side by side."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .montecarlo import MonteCarloResult

__all__ = ["plot_distributions", "plot_comparison", "DEFAULT_COLUMNS"]

#: (column, axis label, factor) shown by default; angles in degrees.
DEFAULT_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("camera_deviation_max", "largest camera direction change (deg)", 180.0 / np.pi),
    ("camera_rate_rms", "RMS camera angular rate (deg/s)", 180.0 / np.pi),
    ("f_cam_peak", "peak force on the camera (N)", 1.0),
    ("excursion_phi", "largest phi excursion (deg)", 180.0 / np.pi),
    ("excursion_rho", "largest rho excursion (deg)", 180.0 / np.pi),
    ("lock_index_min", "smallest lock index |sin phi|", 1.0),
)


def _columns(cols: Sequence[str | tuple[str, str, float]] | None) -> list[tuple[str, str, float]]:
    if cols is None:
        return list(DEFAULT_COLUMNS)
    known = {c[0]: c for c in DEFAULT_COLUMNS}
    return [c if isinstance(c, tuple) else known.get(c, (c, c, 1.0)) for c in cols]


def plot_comparison(
    results: Mapping[str, MonteCarloResult],
    columns: Sequence[str | tuple[str, str, float]] | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = None,
    bins: int = 40,
) -> Any:
    """Histograms of each statistic for several designs (e.g. balanced vs unbalanced), with their
    5th, 50th and 95th percentiles marked; only successful samples are shown. Returns the figure
    (saved to ``path`` when given)."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cols = _columns(columns)
    ncol = 3 if len(cols) > 4 else 2
    nrow = -(-len(cols) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.3 * nrow), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (col, label, k) in zip(axes.flat, cols, strict=False):
        vals = {n: np.asarray(r[col], dtype=float)[r.ok] * k for n, r in results.items()}
        finite = np.concatenate([v[np.isfinite(v)] for v in vals.values()] or [np.zeros(1)])
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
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
    for ax in list(axes.flat)[len(cols) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8, title="lines: 5th, 50th, 95th pct", title_fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def plot_distributions(
    result: MonteCarloResult,
    columns: Sequence[str | tuple[str, str, float]] | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = None,
    bins: int = 40,
) -> Any:
    """Histograms with percentiles of one result's statistics."""
    name = str(result.meta.get("label", "samples"))
    return plot_comparison({name: result}, columns, path=path, title=title, bins=bins)
