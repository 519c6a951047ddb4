"""Studies 2 and 3 of the motors-on issue, each written as figures, data and ``summary.md``:

- ``transmissibility``: the camera's attitude response to a sinusoidal rotation of the handle
  (1 deg, about each world axis in turn) over 0.5-30 Hz, motors off and on (a 1 kHz
  hold-attitude controller), through the Monte Carlo lanes: three sine dwells per frequency,
  giving the complex 3x3 of the camera's rotation about each world axis per handle rotation
  about each.
- ``overhead_pass``: a plane at altitude H = 300 m and speed v = 70 m/s passing with lateral
  offsets of 1, 10 and 50 m over a gimbal on a fixed, upright handle. The gimbal as an
  azimuth-elevation mount (phi held at 90 deg: rho is the azimuth, psi the elevation, a keyhole
  at the zenith) against the 2.5-axis strategy (rho turned once to the track, then phi and psi:
  ``designer.pointing_angles(strategy="track-aligned")``): the rates and torques each needs
  (inverse dynamics along the reference), the pointing error with the motors' torque limits
  (joint PID with computed-torque feed-forward, 1 kHz), and the pointing index along the pass.

Run with ``python -m gimbal_rs.control.studies NAME [-o DIR]``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import control, designer, profiles
from ..base import FixedBase, PrescribedBase, _rx, _rz
from ..errors import IntegrationError
from ..montecarlo import run_batch
from ..params import GimbalParams
from ..simulate import simulate
from .analysis import rotation_vector

__all__ = [
    "transmissibility",
    "TransmissibilityResult",
    "AXES",
    "complex_amplitude",
    "orientations",
    "transmissibility_matrix",
    "transmissibility_columns",
    "overhead_pass",
    "PassResult",
    "write_transmissibility",
    "write_overhead_pass",
    "overhead_pass_figure",
    "log_floor",
    "main",
]

FloatArray = NDArray[np.float64]
_DEG = math.pi / 180.0

#: The motors of the studies (as the stabilised scenario's).
MOTOR = control.Motor(torque_limit=1.2, armature=2e-6, viscous=1e-3, coulomb=5e-3, kt=0.3,
                      resistance=8.0)  # fmt: skip
HOLD = control.AttitudeController(kp=20.0, kd=0.5, target="hold", rate=1000.0,
                                  feedforward="gravity")  # fmt: skip


def _figure(width: float, height: float) -> Any:
    """A matplotlib Figure with its own Agg canvas (no pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# -- study 2: transmissibility --------------------------------------------------------------
#: The world axes of the transmissibility matrix, and the handle channel that rotates the
#: upright handle about each (R_H = R_z(yaw) R_y(pitch) R_x(roll), the other two zero).
AXES = ("x", "y", "z")
HANDLE_CHANNELS = ("roll", "pitch", "yaw")
#: Periods of each run fitted: the last ones, after the transient.
FIT_PERIODS = 6

ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class TransmissibilityResult:
    """The camera's small rotation about each world axis per unit small rotation of the handle
    about each, complex (magnitude and phase), per frequency: ``off[k, i, j]`` (motors
    unpowered) and ``on[k, i, j]`` (the hold controller) are the camera's rotation about world
    axis ``AXES[i]`` per handle rotation about world axis ``AXES[j]`` at ``f[k]``; shape
    (len(f), 3, 3). The phase is the camera's lead over the handle."""

    f: FloatArray
    off: ComplexArray
    on: ComplexArray
    amplitude_deg: float
    motor: control.Motor = MOTOR
    controller: control.AttitudeController = HOLD

    def settings(self) -> dict[str, ComplexArray]:
        """``{"off": ..., "on": ...}``."""
        return {"off": self.off, "on": self.on}


def complex_amplitude(t: FloatArray, x: FloatArray, f: float) -> ComplexArray:
    """The complex amplitudes X (one per column of ``x``, (n,) or (n, m)) of the sine at ``f``
    in ``x(t) = Re(X exp(i 2 pi f t)) + a + b t``: least squares, with an offset and a drift."""
    w = 2 * math.pi * f
    a = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t), t - t.mean()])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return np.asarray(c[0] - 1j * c[1])


#: The sweep's initial state: the balanced gimbal at phi = 90 deg, at rest.
TRANSMISSIBILITY_Q0 = (0.0, math.pi / 2, 0.0)


def transmissibility_runs(
    freqs: FloatArray, amplitude_deg: float
) -> tuple[list[PrescribedBase], float, FloatArray]:  # fmt: skip
    """The handles of the sine dwells, three per frequency (run ``3 k + j`` rotates the handle
    about world axis ``AXES[j]`` at ``freqs[k]``: a sine of its ``HANDLE_CHANNELS[j]``), the
    runs' common length (3 s plus 10 periods of the lowest frequency) and output times (at most
    400 per second, 40 per period of the highest frequency)."""
    amp = amplitude_deg * _DEG
    bases = [PrescribedBase(**{ch: profiles.sine(amp, float(f))})
             for f in freqs for ch in HANDLE_CHANNELS]  # fmt: skip
    t_end = 3.0 + 10.0 / float(np.min(freqs))
    n = int(min(40 * float(np.max(freqs)), 400) * t_end) + 1
    return bases, t_end, np.linspace(0.0, t_end, n)


def orientations(base: PrescribedBase, t: FloatArray, q: FloatArray) -> tuple[FloatArray, ...]:
    """The handle's and the camera's orientations R_H and R_C = R_H R_z(rho) R_x(phi) R_z(psi)
    (each (n, 3, 3)) of a run's joint angles ``q`` (n, 3) at times ``t``."""
    _, r_h = base.pose(t)
    q = np.asarray(q, dtype=np.float64)
    return r_h, r_h @ _rz(q[:, 0]) @ _rx(q[:, 1]) @ _rz(q[:, 2])


def transmissibility_matrix(t: FloatArray, r_h: FloatArray, r_c: FloatArray,
                            f: float) -> ComplexArray:  # fmt: skip
    """The complex 3x3 transmissibility at ``f`` from three sine dwells at ``f`` (the handle
    rotated about world x, y, z in turn): ``r_h`` and ``r_c`` (3, n, 3, 3), the runs' handle
    and camera orientations at times ``t``. Over each run's last :data:`FIT_PERIODS` periods,
    the small-rotation vectors (world axes) of ``R_C R_C0^T`` and ``R_H R_H0^T`` (R_0 at the
    window's start, whatever orientation the camera has settled in: unpowered, the balanced
    gimbal falls from phi = 90 deg) are fitted for their complex amplitudes at ``f``: camera
    C (3 axes x 3 runs) and handle H alike, and T = C H^-1."""
    fit = t >= t[-1] - FIT_PERIODS / f
    tf = t[fit]
    cam, hand = np.empty((3, 3), complex), np.empty((3, 3), complex)
    for j in range(3):
        for r, out in ((r_c[j][fit], cam), (r_h[j][fit], hand)):
            out[:, j] = complex_amplitude(tf, rotation_vector(r @ r[0].T), f)
    return np.asarray(np.linalg.solve(hand.T, cam.T).T)


def transmissibility(
    freqs: Sequence[float] | None = None, amplitude_deg: float = 1.0,
    params: GimbalParams | None = None, threads: int | None = None, *,
    motor: control.Motor = MOTOR, controller: control.AttitudeController = HOLD,
) -> TransmissibilityResult:  # fmt: skip
    """The sweep (default 16 frequencies, log-spaced over 0.5-30 Hz) through the Monte Carlo
    lanes: one batch per motor setting (off: ``motor`` unpowered, on: ``motor`` driven by
    ``controller``) of three sine dwells per frequency, the handle rotated about world x, y and
    z (:func:`transmissibility_runs`); every run's last :data:`FIT_PERIODS` periods are fitted
    (:func:`transmissibility_matrix`). The motors' Coulomb friction makes the response depend
    on the amplitude."""
    fs = np.geomspace(0.5, 30.0, 16) if freqs is None else np.asarray(freqs, dtype=float)
    p = GimbalParams.balanced() if params is None else params
    bases, t_end, t = transmissibility_runs(fs, amplitude_deg)
    q0 = np.tile(TRANSMISSIBILITY_Q0, (len(bases), 1))
    out: dict[str, ComplexArray] = {}
    for key, ctl in (("off", None), ("on", controller)):
        r = run_batch(p, q0, base=bases, t_end=t_end, t_eval=t, trajectories=True, motors=motor,
                      controller=ctl, rtol=1e-8, atol=1e-10, threads=threads)  # fmt: skip
        if not r.ok.all():
            raise IntegrationError(f"transmissibility ({key}): runs failed: {r.failed}")
        names = list(r.trajectory_names)
        q = np.asarray(r.trajectories)[..., [names.index(c) for c in ("rho", "phi", "psi")]]
        rot = [orientations(b, t, q[i]) for i, b in enumerate(bases)]
        r_h = np.array([h for h, _ in rot]).reshape(len(fs), 3, len(t), 3, 3)
        r_c = np.array([c for _, c in rot]).reshape(len(fs), 3, len(t), 3, 3)
        out[key] = np.array([transmissibility_matrix(t, r_h[k], r_c[k], float(f))
                             for k, f in enumerate(fs)])  # fmt: skip
    return TransmissibilityResult(fs, out["off"], out["on"], amplitude_deg, motor, controller)


def transmissibility_columns(res: TransmissibilityResult) -> dict[str, FloatArray]:
    """The data file's columns: ``f`` (Hz), then per setting and pair of axes the magnitude and
    the phase (deg, the camera's lead), e.g. ``on_camera_z_per_handle_y_mag`` and
    ``..._phase_deg``."""
    cols = {"f": res.f}
    for key, m in res.settings().items():
        for i, a in enumerate(AXES):
            for j, b in enumerate(AXES):
                name = f"{key}_camera_{a}_per_handle_{b}"
                cols[name + "_mag"] = np.abs(m[:, i, j])
                cols[name + "_phase_deg"] = np.degrees(np.angle(m[:, i, j]))
    return cols


def _cell(v: complex, floor: float) -> str:
    if abs(v) < floor:
        return f"< {floor:.0e}"
    return f"{abs(v):.3g} ({math.degrees(np.angle(v)):+.0f} deg)"


def transmissibility_lines(res: TransmissibilityResult) -> list[str]:
    """The summary's numbers: per setting and pair of axes, the magnitude (and phase) at the
    lowest, middle and highest frequency, and its largest magnitude over the sweep; a pair
    below :func:`transmissibility_floor` at every frequency is left out."""
    pick = sorted({0, len(res.f) // 2, len(res.f) - 1})
    floor = transmissibility_floor(res)
    head = ("| motors | camera about | per handle about | "
            + " | ".join(f"{res.f[k]:.3g} Hz" for k in pick) + " | largest (at) |")  # fmt: skip
    lines = [head, "|" + "---|" * (len(pick) + 4)]
    for key, m in res.settings().items():
        for i, a in enumerate(AXES):
            for j, b in enumerate(AXES):
                v = m[:, i, j]
                k = int(np.argmax(np.abs(v)))
                if abs(v[k]) < floor:
                    continue  # negligible at every frequency
                cells = [_cell(v[n], floor) for n in pick]
                lines.append(f"| {key} | {a} | {b} | " + " | ".join(cells)
                             + f" | {abs(v[k]):.3g} ({res.f[k]:.3g} Hz) |")  # fmt: skip
    return lines


#: Terms of the transmissibility smaller than this fraction of its largest magnitude are
#: negligible: drawn below the figure's axis and given no phase (some are zero by symmetry,
#: to rounding, and their phase is noise).
FLOOR = 1e-5


def transmissibility_floor(res: TransmissibilityResult) -> float:
    """:data:`FLOOR` times the largest magnitude of either setting, down to a power of ten."""
    top = max(float(np.max(np.abs(m))) for m in res.settings().values())
    return float(10.0 ** math.floor(math.log10(FLOOR * top))) if top > 0 else FLOOR


def _rate(ctl: control.AttitudeController) -> str:
    return "continuous" if ctl.rate is None else f"at {ctl.rate:g} Hz"


def write_transmissibility(out: Path, res: TransmissibilityResult | None = None) -> list[Path]:
    res = transmissibility() if res is None else res
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    on = f"motors on: {res.controller.target} attitude, {_rate(res.controller)}"
    styles = {"off": ("o-", "motors off (rotors and friction only)"), "on": ("s-", on)}
    floor = transmissibility_floor(res)
    for kind in ("magnitude", "phase"):
        fig = _figure(10.0, 8.5)
        axes = fig.subplots(3, 3, sharex=True, sharey=True)
        for key, m in res.settings().items():
            fmt, label = styles[key]
            for i in range(3):
                for j in range(3):
                    ax = axes[i, j]
                    mag = np.abs(m[:, i, j])
                    if kind == "magnitude":
                        ax.loglog(res.f, mag, fmt, ms=3, lw=1.0, label=label)
                    else:  # a negligible term's phase is noise (rounding, for exact zeros)
                        ph = np.where(mag >= floor, np.degrees(np.angle(m[:, i, j])), np.nan)
                        ax.semilogx(res.f, ph, fmt, ms=3, lw=1.0, label=label)
        for i, a in enumerate(AXES):
            for j, b in enumerate(AXES):
                ax = axes[i, j]
                ax.set_title(f"camera about {a} / handle about {b}", fontsize=9)
                ax.grid(True, which="both", alpha=0.3)
                if kind == "magnitude":
                    ax.axhline(1.0, color="0.5", lw=0.7, ls="--")
                    ax.set_ylim(bottom=floor)
                else:
                    ax.set_yticks([-180, -90, 0, 90, 180])
            axes[i, 0].set_ylabel("magnitude" if kind == "magnitude" else "phase (deg)")
            axes[2, i].set_xlabel("handle rotation frequency (Hz)")
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"Transmissibility of a {res.amplitude_deg:g} deg handle rotation about "
                     f"each world axis (balanced gimbal): {kind}\n(terms below {floor:.0e}, "
                     f"{FLOOR:g} x the largest magnitude, are negligible: "
                     + ("below the axis)" if kind == "magnitude" else "no phase drawn)"),
                     fontsize=10)  # fmt: skip
        png = out / f"transmissibility{'' if kind == 'magnitude' else '_phase'}.png"
        fig.savefig(png, dpi=110)
        written.append(png)
    cols = transmissibility_columns(res)
    npz = out / "transmissibility.npz"
    arrays: dict[str, Any] = {"off": res.off, "on": res.on, **cols}
    np.savez(npz, **arrays)
    csv = out / "transmissibility.csv"
    np.savetxt(csv, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="", fmt="%.9g")  # fmt: skip
    written += [npz, csv]
    md = out / "summary.md"
    mo, ct = res.motor, res.controller
    md.write_text(
        "# Disturbance rejection versus frequency\n\n"
        f"The handle rotates sinusoidally ({res.amplitude_deg:g} deg) about one world axis at a "
        "time (roll about x, pitch about y, yaw about z); the balanced preset starts at rest at "
        "phi = 90 deg (unpowered, it falls from there and settles). Transmissibility: the "
        "camera's small rotation about each world axis per unit small rotation of the handle "
        "about each, a complex 3x3 per frequency (magnitude, and phase: the camera's lead over "
        "the handle). Both rotations are the small-rotation vectors (world axes) of R R_0^T, "
        f"fitted at the drive frequency over the last {FIT_PERIODS} periods of runs of 3 s plus "
        "10 periods of the lowest frequency (R_0: the orientation at the fit's start). Motors "
        f"off: the motors' rotors ({mo.armature:g} kg m^2) and friction "
        f"({mo.viscous * 1e3:g} mN m s/rad viscous, {mo.coulomb * 1e3:g} mN m Coulomb), no "
        f"torque. Motors on: a {ct.target}-attitude controller (kp = {control._gain_text(ct.kp)} "
        f"N m/rad, kd = {control._gain_text(ct.kd)} N m s/rad, {ct.feedforward} feed-forward) "
        f"{_rate(ct)}, "
        f"{mo.torque_limit:g} N m limits. One Monte Carlo batch per motor setting, three "
        "samples per frequency (each equals `simulate` of its run bit for bit). All nine "
        "magnitudes and phases per frequency are in `transmissibility.csv` and "
        "`transmissibility.npz`.\n\n"
        "![transmissibility](transmissibility.png)\n\n"
        "![transmissibility, phase](transmissibility_phase.png)\n\n"
        "Magnitude (phase) at the lowest, middle and highest frequency, and the largest "
        f"magnitude over the sweep (pairs below {transmissibility_floor(res):.0e}, "
        f"{FLOOR:g} of the largest term, at every frequency left out):\n\n"
        + "\n".join(transmissibility_lines(res))
        + "\n",
        "utf-8",
    )
    written.append(md)
    return written


# -- study 3: the overhead pass ---------------------------------------------------------------
@dataclass(frozen=True)
class PassResult:
    """One strategy at one lateral offset."""

    strategy: str
    offset: float
    t: FloatArray
    q_ref: FloatArray
    qd_ref: FloatArray
    tau_ref: FloatArray
    pointing_index: FloatArray
    lock_index: FloatArray
    error_deg: FloatArray
    tau: FloatArray
    saturated: FloatArray

    def numbers(self) -> dict[str, float]:
        return {
            "peak rate rho (deg/s)": float(np.max(np.abs(self.qd_ref[:, 0])) / _DEG),
            "peak rate phi (deg/s)": float(np.max(np.abs(self.qd_ref[:, 1])) / _DEG),
            "peak rate psi (deg/s)": float(np.max(np.abs(self.qd_ref[:, 2])) / _DEG),
            "peak torque needed (N m)": float(np.max(np.abs(self.tau_ref))),
            "min pointing index": float(np.min(self.pointing_index)),
            "peak pointing error (deg)": float(np.max(self.error_deg)),
            "RMS pointing error (deg)": float(np.sqrt(np.mean(self.error_deg**2))),
            "time saturated (%)": float(100.0 * np.mean(self.saturated)),
        }


def _pass_directions(t: FloatArray, h: float, v: float, offset: float) -> FloatArray:
    p = np.column_stack([v * t, np.full_like(t, offset), np.full_like(t, h)])
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _azel_angles(d: FloatArray) -> FloatArray:
    """phi held at 90 deg: rho is the azimuth of d, psi its elevation (R_C x = Rz(rho) Rx(90)
    Rz(psi) i = (cos psi cos rho, cos psi sin rho, sin psi))."""
    rho = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    psi = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
    return np.column_stack([rho, np.full_like(rho, math.pi / 2), psi])


def overhead_pass(
    offset: float, strategy: str, *, h: float = 300.0, v: float = 70.0, half: float = 15.0,
    params: GimbalParams | None = None, motor: control.Motor = MOTOR,
) -> PassResult:  # fmt: skip
    """One pass (t in [-half, half] s, the plane overhead at t = 0) tracked with ``strategy``
    ``"az-el"`` or ``"2.5-axis"``."""
    p = GimbalParams.balanced() if params is None else params
    t = np.linspace(-half, half, int(200 * 2 * half) + 1)
    d = _pass_directions(t, h, v, offset)
    if strategy == "az-el":
        q = _azel_angles(d)
        joints = (True, False, True)
    elif strategy == "2.5-axis":
        q = designer.pointing_angles(d, strategy="track-aligned", azimuth=0.0).q
        q = np.unwrap(q, axis=0)
        joints = (False, True, True)
    else:
        raise ValueError(f"strategy {strategy!r}: expected 'az-el' or '2.5-axis'")
    refs = [profiles.spline(t, q[:, i]) for i in range(3)]
    qd = np.column_stack([refs[i].derivatives(t)[1] for i in range(3)])
    qdd = np.column_stack([refs[i].derivatives(t)[2] for i in range(3)])
    base = FixedBase()
    tau_ref = designer.inverse_dynamics(p, q, qd, qdd, t=t, base=base).tau
    pidx = designer.pointing_index(q, joints=joints)
    lock = np.abs(np.sin(q[:, 1]))
    pid = control.JointPID(kp=20.0, kd=0.6, reference=refs, rate=1000.0,
                           feedforward="computed_torque")  # fmt: skip
    r = simulate(p, q[0], qd[0], (t[0], t[-1]), base=base, t_eval=t, motors=motor,
                 controller=pid, rtol=1e-8, atol=1e-10)  # fmt: skip
    n = len(r.t)
    cross = np.linalg.norm(np.cross(r.d, d[:n]), axis=1)
    err = np.degrees(np.arctan2(cross, np.sum(r.d * d[:n], axis=1)))
    assert r.control is not None
    sat = r.control.saturated.any(axis=1).astype(float)
    return PassResult(strategy, offset, t, q, qd, np.asarray(tau_ref), pidx, lock, err,
                      r.control.tau, sat)  # fmt: skip


OFFSETS = (1.0, 10.0, 50.0)
STRATEGIES = ("az-el", "2.5-axis")


#: The overhead pass figure's zoomed window around the overhead instant, s.
PASS_ZOOM = 1.0


def log_floor(curves: Sequence[FloatArray]) -> float:
    """The bottom of a log axis that shows every curve above it: a power of ten at least a
    decade below the smallest of the curves' medians of their positive values (a curve that is
    exactly zero, such as a start on the reference, would otherwise pin the axis or vanish)."""
    meds = [float(np.median(c[c > 0])) for c in (np.asarray(x) for x in curves) if np.any(c > 0)]
    return float(10.0 ** math.floor(math.log10(0.1 * min(meds)))) if meds else 1.0


def overhead_pass_figure(runs: Sequence[PassResult], motor: control.Motor = MOTOR) -> Any:
    """Rates, torques, pointing error and pointing index along the passes (left) and in the
    :data:`PASS_ZOOM` s around the overhead instant (right); log axes floored from the data,
    the motors' torque limit in the legend."""
    lim = motor.torque_limit
    rate = [np.max(np.abs(r.qd_ref), axis=1) / _DEG for r in runs]
    tau = [np.max(np.abs(r.tau_ref), axis=1) for r in runs]
    err = [r.error_deg for r in runs]
    floors = [log_floor(c) for c in (rate, tau, err)]
    # per panel row: its curves (one per run, clipped to the log axis' floor), the floor (None:
    # a linear axis), the label
    rows = (
        *(([np.maximum(y, f) for y in c], f, lab) for c, f, lab in zip(
            (rate, tau, err), floors,
            ("fastest joint rate\nneeded (deg/s)", "largest torque\nneeded (N m)",
             f"pointing error with\n{lim:g} N m limits (deg)"), strict=True)),
        ([r.pointing_index for r in runs], None, "pointing index\n(the moving joints)"),
    )  # fmt: skip
    fig = _figure(11.0, 10.5)
    axes = fig.subplots(4, 2, sharex="col", width_ratios=(2, 1))
    offsets = list(dict.fromkeys(r.offset for r in runs))
    # one colour per offset, and a narrower line for each: curves that coincide (the 2.5-axis
    # strategy's barely depends on the offset) show as nested lines, none hidden
    colors = {e: f"C{i}" for i, e in enumerate(offsets)}
    widths = {e: 2.6 - 1.8 * i / max(len(offsets) - 1, 1) for i, e in enumerate(offsets)}
    zoom = [np.abs(r.t) <= PASS_ZOOM for r in runs]
    for (curves, floor, ylabel), ax_row in zip(rows, axes, strict=True):
        for col, ax in enumerate(ax_row):
            for r, y in zip(runs, curves, strict=True):
                label = f"{r.strategy}, offset {r.offset:g} m" if col == 0 else "_zoom"
                ax.plot(r.t, y, color=colors[r.offset], lw=widths[r.offset],
                        ls="-" if r.strategy == "2.5-axis" else "--", label=label)  # fmt: skip
            if floor is not None:
                ax.set_yscale("log")
                ax.set_ylim(bottom=floor)
        ax_row[0].set_ylabel(ylabel)
        shown = np.concatenate([y[z] for y, z in zip(curves, zoom, strict=True)])
        lo, hi = float(np.min(shown)), float(np.max(shown))
        if ax_row is axes[1]:
            hi = max(hi, lim)
        if floor is not None:
            ax_row[1].set_ylim(floor, 2.0 * hi)
        else:
            pad = 0.05 * (hi - lo) or 0.05
            ax_row[1].set_ylim(lo - pad, hi + pad)
    for col, ax in enumerate(axes[1]):
        ax.axhline(lim, color="0.3", lw=0.9, ls=":",
                   label=f"motor torque limit, {lim:g} N m" if col == 0 else "_zoom")  # fmt: skip
    axes[3, 0].set_xlabel("t (s), overhead at t = 0")
    axes[3, 1].set_xlabel(f"t (s): the {PASS_ZOOM:g} s either side of overhead")
    axes[0, 1].set_xlim(-PASS_ZOOM, PASS_ZOOM)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    handles, labels = [], []
    for ax in axes[:, 0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8, frameon=False)
    fig.suptitle("Overhead pass at H = 300 m, v = 70 m/s: az-el mount vs 2.5-axis strategy")
    return fig


def write_overhead_pass(out: Path, runs: list[PassResult] | None = None) -> list[Path]:
    runs = [overhead_pass(e, s) for e in OFFSETS for s in STRATEGIES] if runs is None else runs
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    fig = overhead_pass_figure(runs)
    png = out / "overhead_pass.png"
    fig.savefig(png, dpi=120)
    written.append(png)
    npz = out / "overhead_pass.npz"
    keys = ("t", "q_ref", "qd_ref", "tau_ref", "pointing_index", "error_deg")
    np.savez(npz, **{f"{r.strategy}_{r.offset:g}_{k}": getattr(r, k) for r in runs for k in keys})
    written.append(npz)
    names = list(runs[0].numbers())
    lines = ["| strategy | offset (m) | " + " | ".join(names) + " |",
             "|" + "---|" * (len(names) + 2)]  # fmt: skip
    for r in runs:
        nums = r.numbers()
        lines.append(f"| {r.strategy} | {r.offset:g} | "
                     + " | ".join(f"{nums[k]:.3g}" for k in names) + " |")  # fmt: skip
    md = out / "summary.md"
    md.write_text(
        "# Overhead plane tracking\n\n"
        "A plane at H = 300 m, v = 70 m/s, passing over a gimbal on a fixed, upright handle "
        "with lateral offsets of 1, 10 and 50 m (t = -15 .. 15 s, overhead at t = 0). "
        "**az-el**: phi held at 90 deg, rho the azimuth and psi the elevation; its pointing "
        "index (rho and psi moving) vanishes at the zenith, the keyhole: the closer the pass, "
        "the faster rho must turn through 180 deg. **2.5-axis**: rho turned once to the flight "
        "track (`designer.pointing_angles(strategy='track-aligned')`), then phi and psi track; "
        "the lens passes through the zenith on psi with phi near 90 deg, far from both the "
        "orientation lock (phi = 0) and the pointing keyhole: MODEL.md's old remark that "
        "overhead tracking meets gimbal lock does not hold for this chain. Torques needed: "
        "inverse dynamics along the reference (balanced preset). Pointing error: joint PID "
        "(kp = 20 N m/rad, kd = 0.6 N m s/rad, computed-torque feed-forward) at 1 kHz with "
        "1.2 N m torque limits, 20 g cm^2 rotors and friction. The figure's right column is "
        f"the {PASS_ZOOM:g} s either side of the overhead instant; its log axes start a decade "
        "below the smallest curve's median (the 2.5-axis strategy's pointing error is ~1e-7 "
        "deg).\n\n"
        "![overhead pass](overhead_pass.png)\n\n" + "\n".join(lines) + "\n",
        "utf-8",
    )
    written.append(md)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gimbal_rs.control.studies",
                                 description=__doc__.split("\n\n")[0])  # fmt: skip
    ap.add_argument("study", choices=("transmissibility", "overhead_pass"))
    ap.add_argument("-o", "--out", default="gimbal-rs-out", help="output folder")
    a = ap.parse_args(argv)
    out = Path(a.out) / a.study
    fn: Any = write_transmissibility if a.study == "transmissibility" else write_overhead_pass
    for p in fn(out):
        print(p)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
