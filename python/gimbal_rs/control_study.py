"""Figures and numbers of runs with motors and controllers: the camera's jitter, its attitude
error from the controller's target, and per motor the RMS and peak torque, the time saturated
and the electrical power (the stabilised-camera, transmissibility and tracking studies use them).

The jitter is the project's one definition (as the Monte Carlo statistics compute it): the angle
between the lens direction ``d`` and its slow drift, a first-order low-pass of time constant
``JITTER_TAU`` (0.5 s) renormalised to a unit vector, so that a slow follow of the handle's
heading is not counted as shake. Recomputed here on the output grid.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "JITTER_TAU",
    "jitter",
    "metrics",
    "METRIC_COLUMNS",
    "markdown_table",
    "attitude_error",
    "motor_torque",
]

FloatArray = NDArray[np.float64]

#: The jitter's low-pass time constant, s (the core's JITTER_TAU).
JITTER_TAU = 0.5
_JOINTS = ("rho", "phi", "psi")


def jitter(t: FloatArray, d: FloatArray) -> FloatArray:
    """The jitter angle (deg) at each output time: ``d`` (n, 3) against its slow drift, updated
    over each output interval ``h`` as ``slow += h / (h + tau) (d - slow)``, renormalised."""
    t = np.asarray(t, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    out = np.zeros(len(t))
    if len(t) == 0:
        return out
    slow = d[0].copy()
    for i in range(1, len(t)):
        h = t[i] - t[i - 1]
        slow += h / (h + JITTER_TAU) * (d[i] - slow)
        slow /= np.linalg.norm(slow)
        c = np.cross(d[i], slow)
        out[i] = np.degrees(np.arctan2(np.linalg.norm(c), float(d[i] @ slow)))
    return out


def _p95(x: FloatArray) -> float:
    return float(np.percentile(x, 95.0)) if len(x) else 0.0


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else 0.0


#: The columns of :func:`metrics` in the order the summary shows them, with units.
METRIC_COLUMNS: tuple[tuple[str, str], ...] = (
    ("jitter_rms", "jitter RMS (deg)"),
    ("jitter_p95", "jitter p95 (deg)"),
    ("error_rms", "attitude error from target, RMS (deg)"),
    ("error_p95", "attitude error p95 (deg)"),
    *((f"tau_rms_{j}", f"RMS torque {j} (N m)") for j in _JOINTS),
    *((f"tau_peak_{j}", f"peak torque {j} (N m)") for j in _JOINTS),
    *((f"saturated_{j}", f"time saturated {j} (%)") for j in _JOINTS),
    ("power_mean", "electrical power, mean (W)"),
    ("power_peak", "electrical power, peak (W)"),
)


def metrics(result: Any) -> dict[str, float]:
    """The study's numbers of one run (a SimulationResult; motors off gives zero torques)."""
    out: dict[str, float] = {}
    jit = jitter(result.t, result.d)
    # The first JITTER_TAU is the low-pass settling on the start direction: left out.
    keep = result.t >= result.t[0] + JITTER_TAU
    out["jitter_rms"] = _rms(jit[keep])
    out["jitter_p95"] = _p95(jit[keep])
    c = getattr(result, "control", None)
    if c is None:
        for k, _ in METRIC_COLUMNS[2:]:
            out[k] = 0.0
        return out
    out["error_rms"] = _rms(c.attitude_error[keep])
    out["error_p95"] = _p95(c.attitude_error[keep])
    dt = np.diff(result.t)
    for i, j in enumerate(_JOINTS):
        out[f"tau_rms_{j}"] = _rms(c.tau[:, i])
        out[f"tau_peak_{j}"] = float(np.max(np.abs(c.tau[:, i]))) if len(c.tau) else 0.0
        # Fraction of the time saturated, each output interval counted by its left end.
        sat = c.saturated[:-1, i].astype(float)
        span = float(result.t[-1] - result.t[0])
        out[f"saturated_{j}"] = 100.0 * float(sat @ dt) / span if span > 0 else 0.0
    total = c.power.sum(axis=1)
    out["power_mean"] = float(np.trapezoid(total, result.t) / (result.t[-1] - result.t[0])) \
        if len(result.t) > 1 else 0.0  # fmt: skip
    out["power_peak"] = float(np.max(total)) if len(total) else 0.0
    return out


def markdown_table(rows: Mapping[str, Mapping[str, float]]) -> list[str]:
    """A markdown table, one row per labelled run, the columns of :data:`METRIC_COLUMNS`."""
    head = "| run | " + " | ".join(name for _, name in METRIC_COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(METRIC_COLUMNS) + 1)]
    for label, m in rows.items():
        cells = [f"{m.get(k, 0.0):.3g}" for k, _ in METRIC_COLUMNS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _named(runs: Any) -> list[tuple[str, Any]]:
    if isinstance(runs, Mapping):
        return [(str(k), v) for k, v in runs.items()]
    if isinstance(runs, Sequence):
        return [(str(k), v) for k, v in runs]
    return [("", runs)]


def attitude_error(runs: Any, *, title: str | None = None) -> Any:
    """The camera's jitter (deg) over time and, for runs with a controller, its attitude
    error from the controller's target."""
    import matplotlib.pyplot as plt

    named = _named(runs)
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True, constrained_layout=True)
    for label, r in named:
        axes[0].plot(r.t, jitter(r.t, r.d), lw=0.9, label=label)
        c = getattr(r, "control", None)
        if c is not None:
            axes[1].plot(r.t, c.attitude_error, lw=0.9, label=label)
    axes[0].set_ylabel("jitter (deg)")
    axes[0].set_yscale("symlog", linthresh=0.01)
    axes[1].set_ylabel("error from target (deg)")
    axes[1].set_yscale("symlog", linthresh=0.01)
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def motor_torque(runs: Any, *, title: str | None = None) -> Any:
    """The delivered torque of each motor (N m) over time, the limits dashed; None when no
    run has motors."""
    import matplotlib.pyplot as plt

    named = [(k, r) for k, r in _named(runs) if getattr(r, "control", None) is not None]
    if not named:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 7.0), sharex=True, constrained_layout=True)
    for label, r in named:
        for i, ax in enumerate(axes):
            ax.plot(r.t, r.control.tau[:, i], lw=0.8, label=label)
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"τ {_JOINTS[i]} (N m)")
        ax.grid(True, alpha=0.3)
        for _, r in named:
            lim = r.control.torque_limit
            if np.isfinite(lim[i]):
                ax.axhline(lim[i], ls="--", lw=0.6, color="0.4")
                ax.axhline(-lim[i], ls="--", lw=0.6, color="0.4")
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8, loc="upper right")
    if title:
        fig.suptitle(title)
    return fig
