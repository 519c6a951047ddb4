"""Studies 2 and 3 of the motors-on issue, each written as figures, data and ``summary.md``:

- ``transmissibility``: the camera's attitude response to a sinusoidal rotation of the handle
  (pitch, 1 deg) over 0.5-30 Hz, motors off and on (a 1 kHz hold-attitude controller), through
  the Monte Carlo lanes: one sample per frequency.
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
from ..base import FixedBase, PrescribedBase
from ..errors import IntegrationError
from ..montecarlo import run_batch
from ..params import GimbalParams
from ..simulate import simulate

__all__ = [
    "transmissibility",
    "TransmissibilityResult",
    "overhead_pass",
    "PassResult",
    "write_transmissibility",
    "write_overhead_pass",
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
@dataclass(frozen=True)
class TransmissibilityResult:
    """Camera rotation amplitude over handle rotation amplitude (about the excited axis, world
    j), per frequency: ``off`` with the motors unpowered, ``on`` with the hold controller."""

    f: FloatArray
    off: FloatArray
    on: FloatArray
    amplitude_deg: float


def _amplitude(t: FloatArray, x: FloatArray, f: float) -> float:
    """Least-squares amplitude of the sine at ``f`` in ``x(t)`` (with an offset and a drift)."""
    w = 2 * math.pi * f
    a = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t), t - t.mean()])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return float(math.hypot(c[0], c[1]))


#: The sweep's initial state: the balanced gimbal at phi = 90 deg, at rest.
TRANSMISSIBILITY_Q0 = (0.0, math.pi / 2, 0.0)


def transmissibility_runs(
    freqs: FloatArray, amplitude_deg: float
) -> tuple[list[PrescribedBase], float, FloatArray]:  # fmt: skip
    """Each frequency's handle (a sinusoidal pitch), the runs' common length (3 s plus 10
    periods of the lowest frequency) and output times (at most 400 per second, 40 per period
    of the highest frequency)."""
    amp = amplitude_deg * _DEG
    bases = [PrescribedBase(pitch=profiles.sine(amp, float(f))) for f in freqs]
    t_end = 3.0 + 10.0 / float(np.min(freqs))
    n = int(min(40 * float(np.max(freqs)), 400) * t_end) + 1
    return bases, t_end, np.linspace(0.0, t_end, n)


def transmissibility_point(t: FloatArray, w: FloatArray, f: float, amplitude_deg: float) -> float:
    """The camera's over the handle's rotation amplitude about world j at ``f``, from one
    run's camera angular velocities ``w`` (n, 3, world axes) at times ``t``: the ratio of the
    rates' amplitudes, fitted over the run's last 6 periods (whatever orientation the camera
    has settled in: unpowered, the balanced gimbal falls from phi = 90 deg)."""
    fit = t >= t[-1] - 6.0 / f
    return _amplitude(t[fit], w[fit, 1], f) / (amplitude_deg * _DEG * 2 * math.pi * f)


def transmissibility(
    freqs: Sequence[float] | None = None, amplitude_deg: float = 1.0,
    params: GimbalParams | None = None, threads: int | None = None,
) -> TransmissibilityResult:  # fmt: skip
    """The sweep (default 16 frequencies, log-spaced over 0.5-30 Hz) through the Monte Carlo
    lanes: one batch per motor setting (off, on) of one sample per frequency, each its own
    sinusoidal pitch of the handle (:func:`transmissibility_runs`); every run's last 6 periods
    are fitted."""
    fs = np.geomspace(0.5, 30.0, 16) if freqs is None else np.asarray(freqs, dtype=float)
    p = GimbalParams.balanced() if params is None else params
    bases, t_end, t = transmissibility_runs(fs, amplitude_deg)
    q0 = np.tile(TRANSMISSIBILITY_Q0, (len(fs), 1))
    out: dict[str, list[float]] = {"off": [], "on": []}
    for key, ctl in (("off", None), ("on", HOLD)):
        r = run_batch(p, q0, base=bases, t_end=t_end, t_eval=t, trajectories=True, motors=MOTOR,
                      controller=ctl, rtol=1e-8, atol=1e-10, threads=threads)  # fmt: skip
        if not r.ok.all():
            raise IntegrationError(f"transmissibility ({key}): runs failed: {r.failed}")
        names = list(r.trajectory_names)
        w = np.asarray(r.trajectories)[..., [names.index(c) for c in ("w_x", "w_y", "w_z")]]
        out[key] = [transmissibility_point(t, w[i], float(f), amplitude_deg)
                    for i, f in enumerate(fs)]  # fmt: skip
    return TransmissibilityResult(fs, np.array(out["off"]), np.array(out["on"]), amplitude_deg)


def write_transmissibility(out: Path, res: TransmissibilityResult | None = None) -> list[Path]:
    res = transmissibility() if res is None else res
    out.mkdir(parents=True, exist_ok=True)
    fig = _figure(7.5, 4.5)
    ax = fig.subplots()
    ax.loglog(res.f, res.off, "o-", label="motors off (rotors and friction only)")
    ax.loglog(res.f, res.on, "s-", label="motors on: hold attitude, 1 kHz")
    ax.axhline(1.0, color="0.5", lw=0.7, ls="--")
    ax.set_xlabel("handle rotation frequency (Hz)")
    ax.set_ylabel("camera / handle rotation amplitude")
    ax.set_title(f"Transmissibility of a {res.amplitude_deg:g} deg handle pitch (balanced gimbal)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    png = out / "transmissibility.png"
    fig.savefig(png, dpi=120)
    npz = out / "transmissibility.npz"
    np.savez(npz, f=res.f, off=res.off, on=res.on)
    rows = "\n".join(
        f"| {f:.2f} | {a:.3g} | {b:.3g} |" for f, a, b in zip(res.f, res.off, res.on, strict=True)
    )
    md = out / "summary.md"
    md.write_text(
        "# Disturbance rejection versus frequency\n\n"
        f"The handle pitches sinusoidally ({res.amplitude_deg:g} deg) about the world's j axis; "
        "the balanced preset starts at rest at phi = 90 deg (unpowered, it falls from there and "
        "settles). Transmissibility: the amplitude of the camera's rotation about the same axis "
        "over the handle's (of their angular rates about world j), fitted over the last 6 "
        "periods of runs of 3 s plus 10 periods of the lowest frequency. Motors off: the "
        "motors' rotors (2e-6 kg m^2) and friction "
        "(1 mN m s/rad viscous, 5 mN m Coulomb), no torque. Motors on: a hold-attitude "
        "controller (kp = 20 N m/rad, kd = 0.5 N m s/rad, gravity feed-forward) at 1 kHz, "
        "1.2 N m limits. One Monte Carlo batch per motor setting, a sample per frequency "
        "(each equals `simulate` of its run bit for bit).\n\n"
        "![transmissibility](transmissibility.png)\n\n"
        "| f (Hz) | motors off | motors on |\n|---|---|---|\n" + rows + "\n",
        "utf-8",
    )
    return [png, npz, md]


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


def write_overhead_pass(out: Path, runs: list[PassResult] | None = None) -> list[Path]:
    runs = [overhead_pass(e, s) for e in OFFSETS for s in STRATEGIES] if runs is None else runs
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    fig = _figure(8.5, 10.0)
    axes = fig.subplots(4, 1, sharex=True)
    for r in runs:
        ls = "-" if r.strategy == "2.5-axis" else "--"
        lab = f"{r.strategy}, offset {r.offset:g} m"
        rate = np.max(np.abs(r.qd_ref), axis=1) / _DEG
        axes[0].semilogy(r.t, np.maximum(rate, 1e-3), ls, lw=1.0, label=lab)
        axes[1].plot(r.t, np.max(np.abs(r.tau_ref), axis=1), ls, lw=1.0, label=lab)
        axes[2].semilogy(r.t, np.maximum(r.error_deg, 1e-6), ls, lw=1.0, label=lab)
        axes[3].plot(r.t, r.pointing_index, ls, lw=1.0, label=lab)
    axes[0].set_ylabel("fastest joint rate\nneeded (deg/s)")
    axes[1].set_ylabel("largest torque\nneeded (N m)")
    axes[1].axhline(MOTOR.torque_limit, color="0.4", lw=0.7, ls=":")
    axes[2].set_ylabel("pointing error with\n1.2 N m limits (deg)")
    axes[3].set_ylabel("pointing index\n(the moving joints)")
    axes[3].set_xlabel("t (s), overhead at t = 0")
    axes[0].legend(fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Overhead pass at H = 300 m, v = 70 m/s: az-el mount vs 2.5-axis strategy")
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
        "1.2 N m torque limits, 20 g cm^2 rotors and friction.\n\n"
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
