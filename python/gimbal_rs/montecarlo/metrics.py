"""What each per-sample statistic measures, its unit in the table (SI) and the unit a person
reads it in (degrees for angles: ``summary.md``, tables and figures).

The table of a :class:`~gimbal_rs.montecarlo.MonteCarloResult` holds SI values, as the core
computes them (rad, rad/s, N, J); :data:`METRICS` says for each column what it is and how to
show it, and every figure and summary takes its labels and units from here.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from ..errors import (
    DestabilisingGainWarning,
    GimbalLockWarning,
    GimbalWarning,
    SaturationWarning,
    UnknownNameError,
)
from ._spec import STATUS, succeeded

if TYPE_CHECKING:
    from .results import MonteCarloResult

__all__ = ["Metric", "METRICS", "HEADLINE", "metrics_markdown", "sample_warnings", "warn_samples"]

_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class Metric:
    """One statistic: its column ``name``, the ``unit`` of the table column (SI), the unit it
    is ``shown`` in and the ``factor`` from one to the other, a short ``label`` for axes, and
    what it ``means``."""

    name: str
    unit: str
    shown: str
    factor: float
    label: str
    means: str

    @property
    def axis_label(self) -> str:
        """``label (shown unit)``, for a figure's axis or a table's header."""
        return f"{self.label} ({self.shown})"

    def show(self, value: float) -> float:
        """``value`` (SI, as in the table) in the unit a person reads."""
        return value * self.factor


def _angle(name: str, label: str, means: str) -> Metric:
    return Metric(name, "rad", "deg", _DEG, label, means)


def _rate(name: str, label: str, means: str) -> Metric:
    return Metric(name, "rad/s", "deg/s", _DEG, label, means)


_LIST = (
    _angle(
        "camera_jitter_rms",
        "camera jitter, RMS",
        "RMS over the run (time-weighted) of the angle between the lens direction d(t) and its "
        "slow drift: d passed through a first-order low-pass of time constant 0.5 s (corner "
        "0.32 Hz, the core's JITTER_TAU), renormalised. The shake that reaches the picture, "
        "without the slow heading drift about motor 1. The headline statistic.",
    ),
    _angle(
        "camera_jitter_max",
        "largest camera jitter",
        "The largest angle between the lens direction and its 0.5 s low-passed drift (as "
        "camera_jitter_rms).",
    ),
    _rate(
        "camera_rate_rms",
        "RMS camera angular rate",
        "RMS (time-weighted) of the magnitude of the camera's inertial angular velocity.",
    ),
    _angle(
        "camera_deviation_max",
        "largest pointing change, drift included",
        "The largest angle between the lens direction and its initial direction. It includes "
        "the slow drift in heading about motor 1's axis, so on runs of a few seconds it "
        "saturates near 180 deg - 2 |the lens's elevation at rest| whatever the design: read "
        "the jitter to compare designs.",
    ),
    _angle(
        "camera_rotation_max",
        "largest camera rotation, drift included",
        "The largest rotation angle of the camera's orientation relative to its initial one "
        "(drift included, as camera_deviation_max).",
    ),
    _angle(
        "handle_rotation_max",
        "largest handle rotation",
        "The largest rotation angle of the handle relative to its initial orientation: the "
        "hand's input.",
    ),
    _rate(
        "handle_rate_rms",
        "RMS handle angular rate",
        "RMS (time-weighted) of the magnitude of the handle's angular velocity.",
    ),
    Metric(
        "rotation_transmission",
        "1",
        "–",
        1.0,
        "camera rotation / handle rotation",
        "camera_rotation_max / handle_rotation_max: how much of the hand's largest rotation "
        "reaches the camera; 0 isolates perfectly, 1 follows the handle, above 1 amplifies it. "
        "Includes the drift. (Named `isolation` before; bigger is worse.)",
    ),
    Metric(
        "f_cam_peak",
        "N",
        "N",
        1.0,
        "peak force on the camera",
        "The largest magnitude of the force the gimbal exerts on the camera, F_cam = mc (a_c + "
        "g k): its weight mc g at rest.",
    ),
    _angle("excursion_rho", "largest ρ excursion", "The largest |rho(t) - rho(0)|."),
    _angle("excursion_phi", "largest φ excursion", "The largest |phi(t) - phi(0)|."),
    _angle("excursion_psi", "largest ψ excursion", "The largest |psi(t) - psi(0)|."),
    Metric(
        "lock_index_min",
        "1",
        "–",
        1.0,
        "smallest lock index",
        "The smallest |sin phi| over the run: 0 at gimbal lock (motor 1's and motor 3's axes "
        "parallel).",
    ),
    Metric(
        "energy_change_max",
        "J",
        "J",
        1.0,
        "largest energy change",
        "The largest |E(t) - E(0)| on a base at rest (the integrator's drift when nothing "
        "damps the joints); NaN on a moving base.",
    ),
    *(
        m
        for j, sym in (("rho", "ρ"), ("phi", "φ"), ("psi", "ψ"))
        for m in (
            Metric(
                f"torque_rms_{j}", "N m", "N m", 1.0, f"RMS motor torque {sym}",
                f"RMS (time-weighted) of the torque the {j} motor delivers (its command "
                "clipped at its limit; a joint without a motor passes its command through); 0 "
                "when the sample has no motors.",
            ),
            Metric(
                f"torque_peak_{j}", "N m", "N m", 1.0, f"peak motor torque {sym}",
                f"The largest |torque| the {j} motor delivers; 0 when the sample has no motors.",
            ),
            Metric(
                f"saturated_time_{j}", "s", "s", 1.0, f"time saturated {sym}",
                f"How long the {j} motor's command exceeds its torque limit (the saturation "
                "flag integrated over the steps); 0 without a motor.",
            ),
        )
    ),
    Metric(
        "power_mean", "W", "W", 1.0, "mean electrical power",
        "The motors' electrical power R i^2 + tau qd (i = tau / kt: copper loss plus mechanical "
        "power), summed over the motors with kt and resistance, averaged over the run; 0 when "
        "none has them. Taken at the steps, each step holding the value it starts with "
        "(exact for commands held between control samples, as these torques and the time "
        "saturated are); at output times (stats_at='t_eval') the value read there is the "
        "command in effect just before it, as simulate's control record reads it.",
    ),
    Metric(
        "power_peak", "W", "W", 1.0, "peak electrical power",
        "The largest summed electrical power of the motors with kt and resistance (from 0: "
        "regeneration does not count); 0 when none has them.",
    ),
    _angle(
        "attitude_error_rms", "attitude error from the target, RMS",
        "RMS over the run (time-weighted) of the camera's rotation angle from its controller's "
        "own target, the one definition of simulate's attitude_error output: the orientation "
        "held (the start's, or a hold target's), turned about the vertical by the follow "
        "filter's heading in follow mode (the controller's own state, shaping included), the "
        "lens's angle from a pointing target's direction, or for a JointPID the camera's "
        "orientation at the reference angles. Without a controller: the rotation from the "
        "start orientation. What a controller is tuned to keep small.",
    ),
    _angle(
        "attitude_error_p95", "attitude error from the target, p95",
        "The 95th percentile over the run's time of the attitude error (as attitude_error_rms): "
        "the value it stays at or below 95% of the time (each point weighted by half of each "
        "interval it bounds).",
    ),
    _angle(
        "attitude_error_max", "largest attitude error from the target",
        "The largest attitude error over the run (as attitude_error_rms).",
    ),
)  # fmt: skip

#: Every per-sample statistic, by column name, in the order summaries show them.
METRICS: dict[str, Metric] = {m.name: m for m in _LIST}

#: The statistics a study's figure and summary show first: the jitter, then the rest.
HEADLINE = (
    "camera_jitter_rms",
    "camera_jitter_max",
    "camera_rate_rms",
    "camera_deviation_max",
    "f_cam_peak",
    "lock_index_min",
)


def metrics_markdown(names: Iterable[str] | None = None) -> str:
    """A Markdown table of what the statistics ``names`` (default: all) measure and their
    units."""
    rows = ["| statistic | unit shown (table) | what it measures |", "| --- | --- | --- |"]
    if isinstance(names, str):  # one name, not its letters
        names = [names]
    for n in METRICS if names is None else names:
        if not isinstance(n, str) or n not in METRICS:
            raise UnknownNameError(
                f"metrics_markdown: unknown statistic {n!r}; the statistics are "
                + ", ".join(METRICS)
            )
        m = METRICS[n]
        unit = m.shown if m.shown == m.unit else f"{m.shown} ({m.unit})"
        means = m.means.replace("|", "\\|")  # a bar would end the table's cell
        rows.append(f"| `{m.name}` | {unit} | {means} |")
    return "\n".join(rows)


def sample_warnings(table: Mapping[str, NDArray[Any]], *, motors: bool,
                    start_at_lock: bool = True, control: dict[str, Any] | None = None,
                    params: NDArray[np.float64] | None = None) -> list[GimbalWarning]:  # fmt: skip
    """The warnings a batch's table calls for (a valid result that is almost certainly not what
    was meant), from its columns: with ``motors``, samples that started at gimbal lock
    (``|sin q0_phi|`` within the core's lock tolerance; checked with ``start_at_lock``),
    samples that drew a negative controller gain (``param.controller.kp`` ...), samples with a
    motor saturated for the whole run (``saturated_time_*`` the run's length) and, given the
    study's ``control`` spec and nominal ``params`` (flat), a control rate too low for the
    nominal gains at the first finished sample's start (:func:`gimbal_rs.control.rate_warning`).
    :func:`warn_samples` issues them; a summary can list them (``meta["warnings"]``)."""
    from ..base import FixedBase
    from ..control import rate_warning

    out: list[GimbalWarning] = []
    if not motors:
        return out
    ran = np.asarray(table["status"]) != STATUS["not_run"]
    n = int(ran.sum())
    if control is not None and params is not None:
        done = np.flatnonzero(succeeded(table["status"]))
        if done.size:
            k = int(done[0])
            q0 = np.array([table[f"q0_{j}"][k] for j in ("rho", "phi", "psi")], dtype=np.float64)
            # The joints' inertia does not depend on the handle's pose: a still handle's M.
            m0 = _core.mass_and_forcing(np.asarray(params, dtype=np.float64), FixedBase().spec(),
                                        q0, np.zeros(3), 0.0)[0]  # fmt: skip
            rate = rate_warning(control, m0, float(q0[1]))
            if rate is not None:
                out.append(rate)
    for col in table:
        parts = col.split(".")
        if parts[:2] == ["param", "controller"] and len(parts) >= 3 and parts[2] in GAINS:
            neg = ran & (np.asarray(table[col], dtype=np.float64) < 0)
            if neg.any():
                out.append(DestabilisingGainWarning(
                    f"{int(neg.sum())} of {n} samples drew a negative {col[6:]} (smallest "
                    f"{float(np.min(np.asarray(table[col])[neg])):g}): positive feedback, "
                    "the law pushes the camera away from its target; give the gain's law a "
                    "lower bound of 0 (e.g. truncnormal or uniform on [0, ...])"
                ))  # fmt: skip
    if start_at_lock:
        lock = ran & (np.abs(np.sin(np.asarray(table["q0_phi"], dtype=np.float64)))
                      <= _core.DESIGNER_LOCK_TOL)  # fmt: skip
        if lock.any():
            out.append(GimbalLockWarning(
                f"{int(lock.sum())} of {n} motors-on samples start at gimbal lock (phi = 0 at "
                "t = 0: motor 1's and motor 3's axes aligned, so the motors cannot turn the "
                "camera about one axis): the static equilibrium each sample starts in by "
                "default is the lock itself for a balanced design. Start where the stabiliser "
                "holds the camera, e.g. initial=Initial(mode='given', q=[0, math.pi / 2, 0]) "
                "(as the shipped mc_stabilised study does)"
            ))  # fmt: skip
    good = succeeded(table["status"])
    t_run = np.asarray(table["t_final"], dtype=np.float64)
    for j in ("rho", "phi", "psi"):
        col = f"saturated_time_{j}"
        if col not in table:
            continue
        sat = good & (t_run > 0) & (np.asarray(table[col]) >= t_run * (1.0 - 1e-9))
        if sat.any():
            out.append(SaturationWarning(
                f"{int(sat.sum())} of {n} samples had the {j} motor saturated for the whole "
                "run (its command beyond its torque limit throughout): the controller never "
                "had authority there; raise the torque limit, or lower the gains"
            ))  # fmt: skip
    return out


#: The controller gains a study may draw (``vary`` keys ``controller.<gain>[.<joint>]``).
GAINS = ("kp", "ki", "kd")


def warn_samples(result: MonteCarloResult, *, motors: bool, start_at_lock: bool = True,
                 control: dict[str, Any] | None = None, params: NDArray[np.float64] | None = None,
                 stacklevel: int = 3) -> None:  # fmt: skip
    """Issue :func:`sample_warnings` for a MonteCarloResult (Python ``warnings``) and record
    their messages in ``result.meta["warnings"]``."""
    found = sample_warnings(result.table, motors=motors, start_at_lock=start_at_lock,
                            control=control, params=params)  # fmt: skip
    for w in found:
        warnings.warn(w, stacklevel=stacklevel)
    if found:
        result.meta["warnings"] = [str(w) for w in found]
