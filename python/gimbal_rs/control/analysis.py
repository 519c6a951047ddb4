"""Figures and numbers of runs with motors and controllers: the camera's jitter, its attitude
error from the controller's target, and per motor the RMS and peak torque, the time saturated
and the electrical power (the stabilised-camera, transmissibility and tracking studies use them).

The jitter is the camera's attitude error with the commanded slow follow removed: the angle
between R_C and the follow target, the start orientation turned about the vertical by the
handle's heading through a first-order lag of ``FOLLOW_TAU`` (0.5 s), the follow-mode
controller's own target, here recomputed on the output grid for every run (motors off too), so
that all runs are measured alike. :func:`direction_jitter` is the Monte Carlo statistics' other
measure (the lens direction against its own 0.5 s low-pass; direction only, no roll).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "JITTER_TAU",
    "FOLLOW_TAU",
    "rotation_vector",
    "follow_error",
    "direction_jitter",
    "metrics",
    "METRIC_COLUMNS",
    "markdown_table",
    "summary_lines",
    "attitude_error",
    "motor_torque",
]

FloatArray = NDArray[np.float64]

#: The direction jitter's low-pass time constant, s (the core's JITTER_TAU).
JITTER_TAU = 0.5
#: The follow target's lag, s (the shipped follow-mode controller's follow_tau).
FOLLOW_TAU = 0.5
_JOINTS = ("rho", "phi", "psi")


def _rz(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((*np.shape(a), 3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1], r[..., 2, 2] = c, -s, s, c, 1.0
    return r


def rotation_vector(r: FloatArray) -> FloatArray:
    """The rotation vectors (n, 3: axis times angle, rad) of rotation matrices ``r`` (n, 3, 3),
    from their skew part and trace (accurate near 0 and to within rounding up to pi). For
    ``r = R R0^T`` it is the rotation from R0 to R in the axes R and R0 are given in (world)."""
    r = np.asarray(r, dtype=np.float64)
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    skew = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                     r[..., 1, 0] - r[..., 0, 1]], axis=-1) / 2.0  # fmt: skip
    sin = np.linalg.norm(skew, axis=-1)
    angle = np.arctan2(sin, cos)
    # angle / sin -> 1 as the angle -> 0 (sin = 0 exactly only for the identity, or at pi)
    scale = np.divide(angle, sin, out=np.ones_like(sin), where=sin > 0.0)
    return np.asarray(skew * scale[..., None])


def follow_error(t: FloatArray, r_h: FloatArray, r_c: FloatArray,
                 tau: float = FOLLOW_TAU) -> FloatArray:  # fmt: skip
    """The angle (deg) between the camera's orientation ``r_c`` (n, 3, 3) and the follow target:
    ``Rz(psi_f - psi_f(t0)) R_C(t0)``, psi_f the handle's heading (of x_H, unwrapped) through
    ``psi_f += (1 - exp(-h / tau)) (psi_H - psi_f)`` over each output interval h. Runs on one
    time grid may be stacked in front: ``r_h`` and ``r_c`` (..., n, 3, 3) give (..., n), each
    run's exactly as alone."""
    t = np.asarray(t, dtype=np.float64)
    r_h = np.asarray(r_h, dtype=np.float64)
    r_c = np.asarray(r_c, dtype=np.float64)
    yaw = np.unwrap(np.arctan2(r_h[..., 1, 0], r_h[..., 0, 0]), axis=-1)
    f = np.empty_like(yaw)
    if len(t):
        f[..., 0] = yaw[..., 0]
    for i in range(1, len(t)):
        f[..., i] = f[..., i - 1] + (1.0 - np.exp(-(t[i] - t[i - 1]) / tau)) * (
            yaw[..., i] - f[..., i - 1])  # fmt: skip
    target = _rz(f - f[..., :1] if len(t) else f) @ r_c[..., :1, :, :]
    rel = np.einsum("...nji,...njk->...nik", target, r_c)
    return np.degrees(np.linalg.norm(rotation_vector(rel), axis=-1))


def direction_jitter(t: FloatArray, d: FloatArray) -> FloatArray:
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
    ("direction_jitter_rms", "lens-direction jitter RMS (deg)"),
    ("error_rms", "error from the controller's target, RMS (deg)"),
    *((f"tau_rms_{j}", f"RMS torque {j} (N m)") for j in _JOINTS),
    *((f"tau_peak_{j}", f"peak torque {j} (N m)") for j in _JOINTS),
    *((f"saturated_{j}", f"time saturated {j} (%)") for j in _JOINTS),
    ("power_mean", "electrical power, mean (W)"),
    ("power_peak", "electrical power, peak (W)"),
)


def metrics(result: Any) -> dict[str, float]:
    """The study's numbers of one run (a SimulationResult; motors off gives zero torques)."""
    out: dict[str, float] = {}
    jit = follow_error(result.t, result.R_H, result.R_C)
    out["jitter_rms"] = _rms(jit)
    out["jitter_p95"] = _p95(jit)
    # The first JITTER_TAU is the low-pass settling on the start direction: left out.
    keep = result.t >= result.t[0] + JITTER_TAU
    out["direction_jitter_rms"] = _rms(direction_jitter(result.t, result.d)[keep])
    c = getattr(result, "control", None)
    if c is None:
        for k, _ in METRIC_COLUMNS[3:]:
            out[k] = 0.0
        out["controlled"] = 0.0
        return out
    out["controlled"] = 1.0
    out["error_rms"] = float(np.degrees(_rms(c.attitude_error)))  # rad in the record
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
        cells = [
            "–" if k == "error_rms" and not m.get("controlled") else f"{m.get(k, 0.0):.3g}"
            for k, _ in METRIC_COLUMNS
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def summary_lines(sr: Any) -> list[str]:
    """The motors-and-controller section of a scenario's summary (nothing when no run has
    motors): the :func:`metrics` of every run that completed."""
    done = [r for r in sr.runs if r.result is not None]
    if not any(getattr(r.result, "control", None) is not None for r in done):
        return []
    rows = {}
    for r in done:
        m = metrics(r.result)
        if r.variant.controller is None:
            m["controlled"] = 0.0
        rows[r.variant.label] = m
    return [
        "Motors and controller (jitter: the camera's attitude from the follow target, the start "
        f"orientation turned with the handle's heading through a {FOLLOW_TAU:g} s lag, so that "
        "the commanded slow follow is not counted; lens-direction jitter: the Monte Carlo "
        f"statistic, d against its {JITTER_TAU:g} s low-pass; torques delivered; power: "
        "electrical, all motors, R i^2 + tau qd):",
        "",
        *markdown_table(rows),
        "",
    ]


#: The two jitter measures of :func:`attitude_error`: (label, line style).
_JITTER_LINES = (("attitude from the follow target", "-"), ("lens-direction jitter", "--"))


def attitude_error(runs: Any, *, title: str | None = None) -> Any:
    """The camera's jitter over time, one panel per run (so that no run hides another; the
    panels share their axes): its attitude from the follow target (deg, solid) and the
    lens-direction jitter (deg, dashed), each run in its colour, with the RMS of both."""
    from ..plot import _colors, _finish, _named, _new_figure

    named = _named(runs)
    fig, axes = _new_figure(len(named), height=1.5 if len(named) > 2 else 2.2)
    for ax in axes[1:, 0]:
        ax.sharey(axes[0, 0])
    for (label, r), color, ax in zip(named, _colors(len(named)), axes[:, 0], strict=True):
        keep = r.t >= r.t[0] + JITTER_TAU
        # the RMS as metrics() takes them (the lens jitter after its low-pass settled)
        att, lens = follow_error(r.t, r.R_H, r.R_C), direction_jitter(r.t, r.d)
        rms = (_rms(att), _rms(lens[keep]))
        for (_, ls), y in zip(_JITTER_LINES, (att, lens), strict=True):
            ax.plot(r.t, y, color=color, ls=ls, lw=0.9,
                    label=(label or "run") if ls == "-" else "_jitter")  # fmt: skip
        ax.set_title(f"{label + ': ' if label else ''}RMS {rms[0]:.3g} deg from the target, "
                     f"{rms[1]:.3g} deg lens-direction jitter", fontsize=8, loc="left")  # fmt: skip
        ax.set_ylabel("jitter (deg)")
        ax.set_yscale("symlog", linthresh=0.01)
    # the line styles' key, in the legend after the runs
    for what, ls in _JITTER_LINES:
        axes[-1, 0].plot([], [], color="0.3", ls=ls, lw=0.9, label=what)
    return _finish(fig, axes, named, title, "camera jitter: attitude from the follow target "
                   "(solid) and lens-direction jitter (dashed), one panel per run")  # fmt: skip


def motor_torque(runs: Any, *, title: str | None = None) -> Any:
    """The torque each motor delivers (N m) over time, each run its colour and line style
    (runs that coincide, such as motors off, all stay visible), the motors' torque limits
    dotted and in the legend (zero for runs without motors)."""
    from ..plot import _colors, _finish, _linestyles, _named, _new_figure

    named = _named(runs)
    fig, axes = _new_figure(3, height=1.9)
    limits: set[float] = set()
    n = len(named)
    for k, ((label, r), color, ls) in enumerate(
        zip(named, _colors(n), _linestyles(n), strict=True)
    ):
        c = getattr(r, "control", None)
        tau = np.zeros((len(r.t), 3)) if c is None else c.tau
        lw = 2.2 - 1.4 * k / max(n - 1, 1)  # the first drawn widest: coinciding lines nest
        for i in range(3):
            axes[i, 0].plot(r.t, tau[:, i], color=color, ls=ls, lw=lw, label=label or None)
        if c is not None:
            limits.update(float(x) for x in c.torque_limit if np.isfinite(x))
    for i, j in enumerate(_JOINTS):
        axes[i, 0].set_ylabel(f"torque on {j} (N m)")
        for m, lim in enumerate(sorted(limits)):
            for sign in (1.0, -1.0):
                axes[i, 0].axhline(sign * lim, color="0.4", ls=":", lw=0.8 + 0.6 * m,
                                   label=f"torque limit ±{lim:g} N m")  # fmt: skip
    return _finish(fig, axes, named, title, "torque delivered by each motor")
