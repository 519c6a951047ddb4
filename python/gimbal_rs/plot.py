"""Figures, stills and the 3D animation of simulation results (matplotlib, headless Agg).

Every function takes one result or several labelled ones (``[("balanced", res1), ...]`` or a
``{label: result}`` mapping) and returns a :class:`matplotlib.figure.Figure` that is not attached
to pyplot: save it with ``fig.savefig(path)``; nothing here touches pyplot's global state.
Each figure has its own title ("force on the camera, in frame C"); ``title=`` (a study's name)
goes before it ("balance: force on the camera, in frame C"). Angles are in degrees, lengths of
the base's motion in mm, forces in N, energies in J. Stills and animations take their view
(``view=(elevation, azimuth)``, ``follow=``) and say it in the figure.

>>> from gimbal_rs import plot  # doctest: +SKIP
>>> plot.angles({"released at 30 deg": result}).savefig("angles.png")  # doctest: +SKIP
>>> plot.animate(result, "gimbal.gif")  # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ._files import output_path, writing
from ._validate import array, count
from .errors import GimbalError, InvalidParameterError, OutputFileError
from .simulate import SimulationResult
from .studies.objects import DEFAULT_FRAMES, MAX_FRAMES, MAX_STILLS
from .summary import conservative

if TYPE_CHECKING:
    from matplotlib.layout_engine import ConstrainedLayoutEngine

__all__ = [
    "angles",
    "rates",
    "direction",
    "camera_force",
    "joint_forces",
    "energy",
    "lock",
    "base_motion",
    "figure",
    "FIGURES",
    "stills",
    "still",
    "animate",
    "camera_azimuth_elevation",
    "ffmpeg_executable",
    "VIEW",
]

Runs = Any  # a result, a sequence of results or of (label, result) pairs, or a mapping
Named = list[tuple[str, Any]]
FloatArray = NDArray[np.float64]

#: The default 3D view of stills and animations: (elevation, azimuth) in degrees.
VIEW = (22.0, -58.0)

_UNITS = {"rho": "deg", "phi": "deg", "psi": "deg", "x": "m"}
_SYMBOL = {"rho": "ρ", "phi": "φ", "psi": "ψ", "x": "x"}


# -- helpers -----------------------------------------------------------------------------------
_RUNS_FORMS = (
    "a SimulationResult, a sequence of them or of (label, result) pairs, or a mapping "
    "label -> result"
)


def _result(r: object, where: str) -> SimulationResult:
    if not isinstance(r, SimulationResult):
        raise InvalidParameterError(
            f"{where} = {r!r:.80}: expected a gimbal_rs.SimulationResult (what simulate returns)"
        )
    return r


def _named(runs: Runs) -> Named:
    """Normalise the accepted forms of ``runs`` to a list of (label, result)."""
    if isinstance(runs, SimulationResult):
        return [("", runs)]
    if isinstance(runs, Mapping):
        items = [(str(k), v) for k, v in runs.items()]
    elif isinstance(runs, (str, bytes)) or not isinstance(runs, (Sequence, np.ndarray)):
        raise InvalidParameterError(f"runs = {runs!r:.80}: expected {_RUNS_FORMS}")
    else:
        items = [
            (str(r[0]), r[1]) if isinstance(r, tuple) and len(r) == 2 else (f"run {i + 1}", r)
            for i, r in enumerate(runs)
        ]
    if not items:
        raise InvalidParameterError(f"runs is empty: no results to plot; give {_RUNS_FORMS}")
    return [(label, _result(r, f"runs[{label!r}]")) for label, r in items]


def figure_path(path: object, what: str) -> Path:
    """``path`` checked before a figure is drawn to be saved there: a file name (not a folder)
    in a folder that exists, with a suffix matplotlib can write (none: PNG); else
    InvalidParameterError or OutputFileError, so that no figure is drawn for nothing."""
    p = output_path(path, what)
    kinds = FigureCanvasAgg.get_supported_filetypes()
    if p.suffix and p.suffix[1:].lower() not in kinds:
        raise InvalidParameterError(
            f"{what}: {p}: matplotlib cannot write a {p.suffix!r} file; use one of "
            + ", ".join("." + k for k in sorted(kinds))
        )
    _parent_exists(p, what)
    return p


def _parent_exists(p: Path, what: str) -> None:
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputFileError(f"{what}: cannot write {p}: the folder {parent} does not exist")


def _new_figure(
    nrows: int, ncols: int = 1, *, height: float = 1.9, width: float = 8.0, sharex: bool = True
) -> tuple[Figure, NDArray[Any]]:
    fig = Figure(figsize=(width, 0.8 + height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def _finish(fig: Figure, axes: NDArray[Any], named: Named, title: str | None, what: str) -> Figure:
    """Common decoration: time label, grid, one legend of the variants, and the figure's own
    title ``what``, after ``title`` (the study's name) when given."""
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles:
        fig.legend(
            list(handles.values()),
            list(handles),
            loc="outside lower center",
            fontsize="small",
            ncols=min(len(handles), 3),
            frameon=False,
        )
    fig.suptitle(f"{title}: {what}" if title else what[:1].upper() + what[1:], fontsize="medium")
    return fig


def _colors(n: int) -> list[str]:
    base = ["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9"]
    return [base[i % len(base)] for i in range(n)]


#: Line styles given to runs or designs in turn, with their colours, where their curves may
#: coincide (so that one drawn over another still shows, and in grey print).
LINESTYLES = ("-", "--", "-.", ":")


def _linestyles(n: int) -> list[str]:
    return [LINESTYLES[i % len(LINESTYLES)] for i in range(n)]


def _coord_values(res: SimulationResult, j: int, name: str, rate: bool) -> FloatArray:
    a = np.asarray(res.qd if rate else res.q)[:, j]
    return np.degrees(a) if name != "x" else a


def _coordinates(named: Named) -> tuple[str, ...]:
    coords: tuple[str, ...] = ()
    for _, r in named:
        c = tuple(r.coordinates)
        if len(c) > len(coords):
            coords = c
    return coords


# -- time-series figures -----------------------------------------------------------------------
def angles(runs: Runs, *, title: str | None = None) -> Figure:
    """Joint angles rho, phi, psi (deg) over time, and the base coordinate x (m) if present."""
    return _coords_figure(runs, rate=False, title=title)


def rates(runs: Runs, *, title: str | None = None) -> Figure:
    """Joint rates (deg/s) over time, and the base velocity x' (m/s) if present."""
    return _coords_figure(runs, rate=True, title=title)


def _coords_figure(runs: Runs, *, rate: bool, title: str | None) -> Figure:
    named = _named(runs)
    coords = _coordinates(named)
    fig, axes = _new_figure(len(coords))
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        for j, c in enumerate(res.coordinates):
            axes[coords.index(c), 0].plot(
                res.t, _coord_values(res, j, c, rate), color=color, lw=1.2, label=label or None
            )
    for i, c in enumerate(coords):
        unit = _UNITS[c] + ("/s" if rate else "")
        sym = _SYMBOL[c] + ("'" if rate else "")
        axes[i, 0].set_ylabel(f"{sym} ({unit})")
    what = "joint rates" if rate else "joint angles"
    if "x" in coords:
        what += " and base " + ("velocity" if rate else "displacement")
    return _finish(fig, axes, named, title, what)


def camera_azimuth_elevation(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Azimuth (about k, from i, unwrapped) and elevation (above the horizontal plane) in deg of
    the camera's pointing direction ``d`` (n, 3)."""
    d = np.asarray(d, dtype=np.float64)
    az = np.degrees(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))
    el = np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))
    return az, el


def direction(runs: Runs, *, title: str | None = None) -> Figure:
    """The camera's pointing direction x_C as azimuth and elevation (deg) over time."""
    named = _named(runs)
    fig, axes = _new_figure(2)
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        az, el = camera_azimuth_elevation(res.d)
        axes[0, 0].plot(res.t, az, color=color, lw=1.2, label=label or None)
        axes[1, 0].plot(res.t, el, color=color, lw=1.2)
    axes[0, 0].set_ylabel("azimuth (deg)")
    axes[1, 0].set_ylabel("elevation (deg)")
    return _finish(fig, axes, named, title, "camera pointing direction (lens axis x_C)")


def camera_force(runs: Runs, *, title: str | None = None) -> Figure:
    """The force the gimbal exerts on the camera, in frame C (N): its three components and its
    magnitude, with the camera's weight mc g for reference (the report's balance figure)."""
    named = _named(runs)
    fig, axes = _new_figure(4, height=1.7)
    weights = set()
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        f = np.asarray(res.F_cam)
        for i in range(3):
            axes[i, 0].plot(res.t, f[:, i], color=color, lw=1.1, label=label or None)
        axes[3, 0].plot(res.t, np.linalg.norm(f, axis=1), color=color, lw=1.2)
        p = getattr(res, "params", None)
        if p is not None:
            weights.add(round(float(p.mc) * float(p.g), 9))
    for i, comp in enumerate(("x_C", "y_C", "z_C")):
        axes[i, 0].set_ylabel(f"F along {comp} (N)")
    axes[3, 0].set_ylabel("|F_cam| (N)")
    for w in sorted(weights):
        axes[3, 0].axhline(w, color="0.4", ls=":", lw=1.0, label=f"camera weight mc·g = {w:.2f} N")
    return _finish(fig, axes, named, title, "force on the camera, in frame C")


def joint_forces(runs: Runs, *, title: str | None = None) -> Figure:
    """Magnitudes of the joint reaction forces F_C (on the camera), F_A2 (on arm 2 and motor 3)
    and F_A1 (on arm 1 and motor 2), in N."""
    named = _named(runs)
    fig, axes = _new_figure(3, height=1.7)
    names = (
        ("F_C", "camera joint |F_C| (N)"),
        ("F_A2", "arm 2 joint |F_A2| (N)"),
        ("F_A1", "arm 1 joint |F_A1| (N)"),
    )
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        for i, (f, _) in enumerate(names):
            axes[i, 0].plot(
                res.t,
                np.linalg.norm(np.asarray(getattr(res, f)), axis=1),
                color=color,
                lw=1.1,
                label=label or None,
            )
    for i, (_, lab) in enumerate(names):
        axes[i, 0].set_ylabel(lab)
    return _finish(fig, axes, named, title, "joint reaction forces (parent on child)")


def energy(runs: Runs, *, title: str | None = None) -> Figure:
    """Total energy change E(t) - E(0) (J) and kinetic energy T (J) over time.

    On a fixed base without damping (:func:`gimbal_rs.summary.conservative`) E is conserved and
    its change is the integrator's drift; on a moving base or with damping the change is the
    work done on the gimbal (by the hand or the pushing force, less what the damping takes).
    The labels say which of the two the figure shows."""
    named = _named(runs)
    fig, axes = _new_figure(2)
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        e = np.asarray(res.E)
        axes[0, 0].plot(res.t, e - e[0], color=color, lw=1.2, label=label or None)
        axes[1, 0].plot(res.t, res.T, color=color, lw=1.2)
    kinds = {conservative(res) for _, res in named}
    if kinds == {True}:
        ylabel, what = "E − E(0), drift (J)", "energy: integrator drift of E = T + V, and T"
    elif kinds == {False}:
        ylabel = "E − E(0), work done (J)"
        what = "energy: change of E = T + V (the work done on the gimbal), and T"
    else:
        ylabel = "E − E(0) (J)"
        what = (
            "energy: change of E = T + V (drift where nothing drives or damps, "
            "work done elsewhere), and T"
        )
    axes[0, 0].set_ylabel(ylabel)
    axes[0, 0].ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axes[1, 0].set_ylabel("kinetic energy T (J)")
    return _finish(fig, axes, named, title, what)


def lock(runs: Runs, *, title: str | None = None) -> Figure:
    """Gimbal lock: the lock index |sin φ| next to the rho and psi rates and their sum.

    Near phi = 0 motor 1's and motor 3's axes align; the camera's orientation then depends on
    rho + psi only, so rho' and psi' may be large and opposite while their sum stays moderate.
    """
    named = _named(runs)
    fig, axes = _new_figure(4, height=1.6)
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        qd = np.degrees(np.asarray(res.qd))
        axes[0, 0].plot(res.t, res.lock_index, color=color, lw=1.2, label=label or None)
        axes[1, 0].plot(res.t, qd[:, 0], color=color, lw=1.1)
        axes[2, 0].plot(res.t, qd[:, 2], color=color, lw=1.1)
        axes[3, 0].plot(res.t, qd[:, 0] + qd[:, 2], color=color, lw=1.1)
    axes[0, 0].set_ylabel("lock index |sin φ| (–)")
    axes[0, 0].set_ylim(-0.03, 1.03)
    axes[1, 0].set_ylabel("ρ' (deg/s)")
    axes[2, 0].set_ylabel("ψ' (deg/s)")
    axes[3, 0].set_ylabel("ρ' + ψ' (deg/s)")
    return _finish(fig, axes, named, title, "gimbal lock: lock index and the ρ, ψ rates")


#: The base's channels as :func:`base_motion` shows them: (name, axis label, factor from SI).
_BASE_CHANNELS = (
    ("px", "base px (mm)", 1e3),
    ("py", "base py (mm)", 1e3),
    ("pz", "base pz (mm)", 1e3),
    ("roll", "base roll (deg)", 180.0 / math.pi),
    ("pitch", "base pitch θ (deg)", 180.0 / math.pi),
    ("yaw", "base yaw (deg)", 180.0 / math.pi),
)
#: A channel whose range over a run stays below this (m or rad) does not move.
_STILL = 1e-9


def _base_channels(res: SimulationResult) -> FloatArray:
    """The base's pose as docs/MODEL.md's channels (n, 6): px, py, pz (m; pz without h0) and roll,
    pitch, yaw (rad, unwrapped), read from the result's ``p1`` and ``R_H``."""
    p = np.array(res.p1, dtype=np.float64)
    p[:, 2] -= float(res.params.h0)
    r = np.asarray(res.R_H, dtype=np.float64)
    # R_H = R_z(yaw) R_y(pitch) R_x(roll)
    pitch = -np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    ang = np.unwrap(np.stack([roll, pitch, yaw], -1), axis=0)
    return np.concatenate([p, ang], axis=1)


def base_motion(runs: Runs, *, title: str | None = None) -> Figure | None:
    """The base's motion: the channels among px, py, pz (mm) and roll, pitch, yaw (deg) that
    move in some run, plus the driving force (N) when a force-driven base is pushed. None when
    nothing moves (every base fixed or still)."""
    named = _named(runs)
    chans = {lab: _base_channels(r) for lab, r in named}
    moving = [
        j
        for j in range(len(_BASE_CHANNELS))
        if any(np.ptp(c[:, j]) > _STILL for c in chans.values() if len(c))
    ]
    forces = {
        lab: np.asarray(r.base.force(r.t), dtype=np.float64)
        for lab, r in named
        if getattr(r.base, "kind", "") == "force"
    }
    forced = any(np.any(f != 0) for f in forces.values())
    nrows = len(moving) + (1 if forced else 0)
    if nrows == 0:
        return None
    fig, axes = _new_figure(nrows, height=1.4)
    for (label, res), color in zip(named, _colors(len(named)), strict=True):
        c = chans[label]
        for row, j in enumerate(moving):
            k = _BASE_CHANNELS[j][2]
            axes[row, 0].plot(res.t, k * c[:, j], color=color, lw=1.1, label=label or None)
        if forced and label in forces:
            axes[-1, 0].plot(res.t, forces[label], color=color, lw=1.1, label=label or None)
    for row, j in enumerate(moving):
        axes[row, 0].set_ylabel(_BASE_CHANNELS[j][1])
    if forced:
        axes[-1, 0].set_ylabel("force on base F (N)")
    still = [_BASE_CHANNELS[j][0] for j in range(len(_BASE_CHANNELS)) if j not in moving]
    what = "base (handle) motion" + (f" ({', '.join(still)} constant)" if still else "")
    return _finish(fig, axes, named, title, what)


def _attitude_error(runs: Sequence[tuple[str, Any]], title: str | None = None) -> Figure | None:
    return _control_analysis().attitude_error(runs, title=title)


def _motor_torque(runs: Sequence[tuple[str, Any]], title: str | None = None) -> Figure | None:
    return _control_analysis().motor_torque(runs, title=title)


#: The figure kinds a scenario may list in ``[output] plots``, by name.
FIGURES: dict[str, Callable[..., Figure | None]] = {
    "angles": angles,
    "rates": rates,
    "direction": direction,
    "camera_force": camera_force,
    "forces": joint_forces,
    "energy": energy,
    "lock": lock,
    "base": base_motion,
    # Runs with motors and a controller (gimbal_rs.control.analysis).
    "attitude_error": _attitude_error,
    "motor_torque": _motor_torque,
}


def _control_analysis() -> Any:
    from .control import analysis

    return analysis


def figure(kind: str, runs: Runs, *, title: str | None = None) -> Figure | None:
    """The figure ``kind`` (a key of :data:`FIGURES`) of ``runs``; None if it does not apply."""
    try:
        fn = FIGURES[kind]
    except KeyError:
        raise InvalidParameterError(
            f"unknown figure {kind!r}; expected one of {', '.join(FIGURES)}"
        ) from None
    return fn(runs, title=title)


# -- the 3D gimbal drawing ---------------------------------------------------------------------
def _rz(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _rx(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2
    )


_BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) / 2
_BOX_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


class _Geometry:
    """Everything the 3D drawing needs, per output sample, computed once from a result."""

    def __init__(self, res: SimulationResult) -> None:
        p = _result(res, "result").params
        self.t = np.asarray(res.t)
        if self.t.size == 0:
            raise InvalidParameterError(
                "result has no output times (a run with t_eval=[]): there is nothing to draw; "
                "run it with t_eval holding the times to show"
            )
        q = np.asarray(res.q)
        self.R_H = np.asarray(res.R_H)
        self.R_A = self.R_H @ _rz(q[:, 0])
        self.R_B = self.R_A @ _rx(q[:, 1])
        self.R_C = np.asarray(res.R_C)
        self.p1, self.p2 = np.asarray(res.p1), np.asarray(res.p2)
        self.p3, self.pc = np.asarray(res.p3), np.asarray(res.pc)
        self.d = np.asarray(res.d)
        self.lock = np.asarray(res.lock_index)
        self.L1b, self.L2a = float(p.L1b), float(p.L2a)
        self.box = np.array([float(p.Lcam), 0.07, float(p.Hcam)])
        self.size = max(0.12, float(p.L1a) + float(p.L1b), float(p.L2a) + float(p.L2b))

    def arms(self, i: int) -> FloatArray:
        """Polyline handle - motor 1 - arm 1 - motor 2 - arm 2 - motor 3 - camera (m, 3)."""
        p1, p2, p3 = self.p1[i], self.p2[i], self.p3[i]
        elbow1 = p1 + self.R_A[i] @ np.array([0.0, 0.0, self.L1b])
        elbow2 = p2 + self.R_B[i] @ np.array([-self.L2a, 0.0, 0.0])
        return np.array([p1, elbow1, p2, elbow2, p3, self.pc[i]])

    def handle(self, i: int) -> FloatArray:
        p1 = self.p1[i]
        return np.array([p1, p1 - self.R_H[i] @ np.array([0.0, 0.0, 0.6 * self.size])])

    def axes_lines(self, i: int) -> list[FloatArray]:
        """Motor axes (z_H through p1, x_A through p2, z_B through p3) as short segments."""
        h = 0.35 * self.size
        out = []
        for p, a in (
            (self.p1[i], self.R_H[i][:, 2]),
            (self.p2[i], self.R_A[i][:, 0]),
            (self.p3[i], self.R_B[i][:, 2]),
        ):
            out.append(np.array([p - h * a, p + h * a]))
        return out

    def camera_faces(self, i: int) -> list[FloatArray]:
        corners = self.pc[i] + (_BOX_CORNERS * self.box) @ self.R_C[i].T
        return [corners[list(f)] for f in _BOX_FACES]

    def lens(self, i: int) -> FloatArray:
        start = self.pc[i] + 0.5 * self.box[0] * self.d[i]
        return np.array([start, start + 0.7 * self.size * self.d[i]])


class _GimbalArtist:
    """Artists for one 3D axes, updated in place frame by frame."""

    def __init__(
        self,
        ax: Any,
        geo: _Geometry,
        *,
        follow: bool,
        view: tuple[float, float] = VIEW,
        trail: float = 1.0,
        bare: bool = False,
    ) -> None:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

        self.ax, self.geo, self.follow, self.trail = ax, geo, follow, trail
        self.half = 0.9 * geo.size
        (self.handle,) = ax.plot([], [], [], color="0.35", lw=6, solid_capstyle="round")
        (self.arm,) = ax.plot([], [], [], color="0.15", lw=2.5)
        self.axis_lines = [
            ax.plot([], [], [], color=c, lw=0.9, ls="--")[0] for c in ("C0", "C1", "C2")
        ]
        self.motors = [
            ax.plot([], [], [], "o", color=c, ms=9, mec="k", mew=0.6)[0] for c in ("C0", "C1", "C2")
        ]
        self.box = Poly3DCollection(
            [np.zeros((4, 3))] * 6, facecolor="0.75", edgecolor="0.1", linewidths=0.6, alpha=0.85
        )
        ax.add_collection3d(self.box)
        (self.lens,) = ax.plot([], [], [], color="C3", lw=2.2)
        (self.tip,) = ax.plot([], [], [], ">", color="C3", ms=6)
        (self.path,) = ax.plot([], [], [], color="C3", lw=0.8, alpha=0.45)
        if bare:
            # No axis boxes (their tick labels cost half of every frame): a floor grid of
            # 5 cm squares fixed in the inertial frame shows scale and base motion instead.
            ax.set_axis_off()
            lo = np.minimum(geo.p1.min(0), geo.pc.min(0)) - 1.2 * geo.size
            hi = np.maximum(geo.p1.max(0), geo.pc.max(0)) + 1.2 * geo.size
            z = float(geo.p1[:, 2].min()) - 0.6 * geo.size
            xs = np.arange(np.floor(lo[0] / 0.05), np.ceil(hi[0] / 0.05) + 1) * 0.05
            ys = np.arange(np.floor(lo[1] / 0.05), np.ceil(hi[1] / 0.05) + 1) * 0.05
            segs = [[(x, ys[0], z), (x, ys[-1], z)] for x in xs]
            segs += [[(xs[0], y, z), (xs[-1], y, z)] for y in ys]
            ax.add_collection3d(Line3DCollection(segs, colors="0.8", linewidths=0.5))
        else:
            ax.set_xlabel("x (m)", fontsize="x-small", labelpad=-6)
            ax.set_ylabel("y (m)", fontsize="x-small", labelpad=-6)
            ax.set_zlabel("z (m)", fontsize="x-small", labelpad=-6)
            ax.tick_params(labelsize=5, pad=-2)
        ax.set_box_aspect((1, 1, 1), zoom=1.35 if bare else 0.9)
        ax.view_init(elev=view[0], azim=view[1])
        p_all = np.concatenate([geo.p1, geo.pc])
        self.center0 = 0.5 * (p_all.min(0) + p_all.max(0))
        self.center0[2] = float(np.mean(geo.p1[:, 2])) + 0.15 * geo.size
        if not follow:
            self._limits(self.center0, max(self.half, 0.55 * float(np.ptp(p_all, 0).max())))

    def _limits(self, c: FloatArray, h: float) -> None:
        self.box_lo, self.box_hi = c - h, c + h
        self.ax.set_xlim(c[0] - h, c[0] + h)
        self.ax.set_ylim(c[1] - h, c[1] + h)
        self.ax.set_zlim(c[2] - h, c[2] + h)

    def _clipped(self, pts: FloatArray) -> FloatArray:
        """``pts`` with those outside the axes' box blanked: matplotlib's 3D lines are not
        clipped, so on a translating base, with the view following the handle, the trail's
        older part would be drawn over the neighbouring panels."""
        out = np.array(pts, dtype=np.float64)
        outside = np.any((out < self.box_lo) | (out > self.box_hi), axis=1)
        out[outside] = np.nan
        return out

    @staticmethod
    def _set(line: Any, pts: FloatArray) -> None:
        line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])

    def update(self, i: int) -> None:
        g = self.geo
        self._set(self.handle, g.handle(i))
        self._set(self.arm, g.arms(i))
        for line, seg in zip(self.axis_lines, g.axes_lines(i), strict=True):
            self._set(line, seg)
        for m, p in zip(self.motors, (g.p1[i], g.p2[i], g.p3[i]), strict=True):
            self._set(m, p[None, :])
        self.box.set_verts(g.camera_faces(i))
        lens = g.lens(i)
        self._set(self.lens, lens)
        self._set(self.tip, lens[1:])
        if self.follow:
            c = g.p1[i] + np.array([0.0, 0.0, 0.15 * g.size])
            self._limits(c, self.half)
        j0 = int(np.searchsorted(g.t, g.t[i] - self.trail))
        tips = g.pc[j0 : i + 1] + 0.5 * g.box[0] * g.d[j0 : i + 1] + 0.7 * g.size * g.d[j0 : i + 1]
        self._set(self.path, self._clipped(tips))


def _times(times: object) -> FloatArray:
    """Still times: one or more finite numbers (s), under the one rule for arrays."""
    what = "one or more finite times (s)"
    a = array("times", times, expected=what, finite=True).reshape(-1)
    if a.size == 0:
        raise InvalidParameterError(f"times = {times!r:.80}: expected {what}")
    return a


def _indices(t: FloatArray, times: FloatArray) -> list[int]:
    return [int(np.argmin(np.abs(t - s))) for s in times]


def _follow(geo: _Geometry, follow: bool | None) -> bool:
    """``follow`` as given, or (None) whether the handle travels more than half the gimbal's
    size, so that a view fixed in space would lose it."""
    if follow is not None and not isinstance(follow, (bool, np.bool_)):
        raise InvalidParameterError(f"follow = {follow!r}: expected True, False or None (auto)")
    if follow is not None:
        return bool(follow)
    return bool(np.ptp(geo.p1, axis=0).max() > 0.5 * geo.size)


def _view(view: object) -> tuple[float, float]:
    elev, azim = array("view", view, shape=(2,), finite=True,
                       expected=f"(elevation, azimuth), finite, in degrees, e.g. {VIEW}").tolist()
    return elev, azim


def _legend_text(view: tuple[float, float], follow: bool) -> str:
    where = "following the handle" if follow else "fixed in space"
    return (
        "motor axes: blue z_H (ρ), orange x_A (φ), green z_B (ψ); red: lens direction x_C\n"
        f"view: elevation {view[0]:g}°, azimuth {view[1]:g}°, {where}"
    )


def _frame_durations(n: int, fps: float) -> list[int]:
    """Display times (ms) of ``n`` GIF frames at ``fps``: GIF counts in 10 ms units, so each is a
    multiple of 10 ms, chosen so that the first k frames last k / fps to within 5 ms (the
    rounding is spread over the frames instead of accumulating)."""
    edges = np.round(np.arange(n + 1) * (100.0 / fps)) * 10
    return [int(d) for d in np.diff(edges)]


class _GifFrames:
    """The GIF's frames, each reduced to a 128-colour palette as it comes (fast octree, so that
    writing the GIF does not quantise every frame again), written with the frame times of
    :func:`_frame_durations` (truncating each to 10 ms, GIF's unit, played up to 15 % fast)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = path
        self.fps = fps
        self.frames: list[Any] = []

    def add(self, rgba: NDArray[np.uint8]) -> None:
        from PIL import Image

        rgb = Image.fromarray(np.ascontiguousarray(rgba[..., :3]))
        self.frames.append(rgb.quantize(colors=128, method=Image.Quantize.FASTOCTREE))

    @staticmethod
    def check(path: Path) -> None:
        """Refuse, before any frame is drawn, a path Pillow cannot write an animation to."""
        from PIL import Image

        Image.init()
        known = Image.registered_extensions()
        if known.get(path.suffix.lower()) not in Image.SAVE_ALL:
            kinds = sorted(e for e, f in known.items() if f in Image.SAVE_ALL)
            raise InvalidParameterError(
                f"animate: {path}: cannot write an animation to a "
                f"{path.suffix or 'suffix-less'!r} file; give a .gif file (Pillow also writes "
                f"{', '.join(kinds)})"
            )

    def finish(self) -> None:
        durations = _frame_durations(len(self.frames), self.fps)
        with writing(self.path, "animate"):
            self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:],
                                duration=durations, loop=0)  # fmt: skip

    def abort(self) -> None:
        self.frames.clear()


class _Mp4Pipe:
    """An H.264 MP4 written by ffmpeg from raw RGBA frames on its stdin, at the frame rate as
    it is (odd sizes padded to even, which yuv420p needs)."""

    def __init__(self, exe: str, path: Path, fps: float, width: int, height: int) -> None:
        import subprocess

        self.path = path
        cmd = [exe, "-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{width}x{height}", "-framerate", repr(float(fps)), "-i", "pipe:0",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p",
               str(path)]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE)  # fmt: skip

    def add(self, rgba: NDArray[np.uint8]) -> None:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(np.ascontiguousarray(rgba).tobytes())
        except BrokenPipeError:
            self.finish()  # ffmpeg has stopped: say why

    def finish(self) -> None:
        assert self.proc.stdin is not None and self.proc.stderr is not None
        try:
            self.proc.stdin.close()
        except BrokenPipeError:
            pass
        with self.proc.stderr:
            err = self.proc.stderr.read().decode("utf-8", "replace").strip()
        if self.proc.wait() != 0:
            raise GimbalError(f"ffmpeg failed writing {self.path} ({self.proc.returncode}): "
                              f"{err[-500:] or 'no message'}")  # fmt: skip

    def abort(self) -> None:
        self.proc.kill()
        for f in (self.proc.stdin, self.proc.stderr):
            if f is not None:
                try:
                    f.close()
                except BrokenPipeError:
                    pass
        self.proc.wait()


def ffmpeg_executable() -> str | None:
    """The ffmpeg that MP4 output uses: matplotlib's (``rcParams["animation.ffmpeg_path"]``,
    by default ``ffmpeg`` on the PATH) when it runs, else the one the ``imageio-ffmpeg``
    package bundles when that is installed, else None."""
    import matplotlib
    from matplotlib.animation import FFMpegWriter

    if FFMpegWriter.isAvailable():
        return str(matplotlib.rcParams["animation.ffmpeg_path"])
    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError):
        return None


def still(
    result: SimulationResult,
    t: float,
    *,
    title: str | None = None,
    view: tuple[float, float] = VIEW,
    follow: bool | None = None,
) -> Figure:
    """One 3D still frame of ``result`` at the output time nearest ``t`` (s); see
    :func:`stills` for the options."""
    return stills(result, [t], title=title, view=view, follow=follow)


def stills(
    result: SimulationResult,
    times: Sequence[float],
    *,
    title: str | None = None,
    view: tuple[float, float] = VIEW,
    follow: bool | None = None,
) -> Figure:
    """3D still frames of ``result`` at the output times nearest ``times`` (s), side by side
    (the report's figure 4).

    Parameters
    ----------
    title : the study's name, put before the figure's own title.
    view : (elevation, azimuth) of the view in degrees (matplotlib's ``view_init``).
    follow : centre each panel on the handle (True) or keep one box fixed in space (False);
        by default it follows when the handle travels more than half the gimbal's size. The
        figure says which.
    """
    ts = _times(times)
    if ts.size > MAX_STILLS:
        raise InvalidParameterError(f"stills: {ts.size} times; at most {MAX_STILLS} panels")
    v = _view(view)
    geo = _Geometry(result)
    n = ts.size
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(3.4 * ncols, 3.4 * nrows + 0.7), layout="constrained")
    FigureCanvasAgg(fig)
    # layout="constrained" just above made the engine a ConstrainedLayoutEngine.
    cast("ConstrainedLayoutEngine", fig.get_layout_engine()).set(w_pad=0.12, wspace=0.06)
    fol = _follow(geo, follow)
    for k, i in enumerate(_indices(geo.t, ts)):
        ax = fig.add_subplot(nrows, ncols, k + 1, projection="3d")
        art = _GimbalArtist(ax, geo, follow=fol, view=v)
        art.update(i)
        ax.set_title(f"t = {geo.t[i]:.2f} s, lock index {geo.lock[i]:.2f}", fontsize="small")
    head = f"{title}: 3D stills" if title else "3D stills"
    fig.suptitle(head, fontsize="medium")
    fig.supxlabel(_legend_text(v, fol), fontsize="x-small", color="0.3")
    return fig


def animate(
    result: SimulationResult,
    path: str | os.PathLike[str],
    *,
    frames: int = DEFAULT_FRAMES,
    fps: float | None = None,
    t_range: tuple[float, float] | None = None,
    title: str | None = None,
    dpi: int = 80,
    mp4: bool | None = None,
    view: tuple[float, float] = VIEW,
    follow: bool | None = None,
) -> list[Path]:
    """Write a 3D animation of ``result``: base (handle), arms, motors with their axes, and the
    camera as a box oriented by R_C with its lens direction.

    Parameters
    ----------
    result : simulation result
        Needs ``t, q, p1, p2, p3, pc, R_H, R_C, d, lock_index, params``.
    path : path
        The GIF file to write (Pillow).
    frames : int
        Number of frames, spread evenly over ``t_range``.
    fps : float, optional
        Frame rate, at most 50 (browsers slow faster GIFs down); by default the animation
        plays in real time, within 4..25 frames per second (a slower or faster playback is
        said in the figure). Frame times are kept to 10 ms in total (GIF's unit).
    t_range : (float, float), optional
        The time window to animate (default: the whole run).
    title : str, optional
        Put before the time in the figure's title.
    dpi : int
        Resolution (the figure is 5 x 5 in).
    mp4 : bool, optional
        Also write ``path`` with suffix ``.mp4`` (H.264, same frames and frame rate); needs
        ffmpeg (:func:`ffmpeg_executable`). Default: when ffmpeg is there.
    view : (float, float)
        (elevation, azimuth) of the view in degrees.
    follow : bool, optional
        Keep the handle in the middle of the view (True) or the view fixed in space (False);
        by default it follows when the handle travels more than half the gimbal's size. The
        figure says which.

    Returns
    -------
    list of Path
        The files written (the GIF, and the MP4 if any).

    Raises
    ------
    GimbalError
        ``mp4=True`` and no ffmpeg found.
    InvalidParameterError, OutputFileError
        A ``path`` that cannot be written (a suffix Pillow writes no animation to, a folder
        that does not exist): refused before any frame is drawn.
    """
    v = _view(view)
    geo = _Geometry(result)
    t = geo.t
    if t_range is None:
        lo, hi = float(t[0]), float(t[-1])
    else:
        tr = _times(t_range)
        if tr.size != 2 or not tr[0] <= tr[1]:
            raise InvalidParameterError(
                f"t_range = {t_range!r:.80}: expected (t0, t1) with t0 <= t1 (s)"
            )
        lo, hi = float(tr[0]), float(tr[1])
    frames = count("frames", frames, lo=2, hi=MAX_FRAMES)
    dpi = count("dpi", dpi, lo=1, hi=1000)
    if mp4 is not None and not isinstance(mp4, bool):
        raise InvalidParameterError(f"mp4 = {mp4!r}: expected True, False or None (auto)")
    idx = _indices(t, np.linspace(lo, hi, frames))
    if fps is None:
        fps = min(25.0, max(4.0, (frames - 1) / max(hi - lo, 1e-9)))
    # GIF keeps a frame's duration in 10 ms units, at most 655 s.
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0.01 <= fps <= 50:
        raise InvalidParameterError(
            f"fps = {fps!r}: expected a frame rate in [0.01, 50] per second"
        )
    speed = fps * (hi - lo) / (frames - 1)
    exe = ffmpeg_executable() if mp4 is not False else None
    if mp4 and exe is None:
        raise GimbalError(
            "mp4=True needs ffmpeg: install it (e.g. apt-get install ffmpeg) or the Python "
            "package imageio-ffmpeg, or pass mp4=False"
        )
    fol = _follow(geo, follow)
    path = output_path(path, "animate")
    _GifFrames.check(path)
    _parent_exists(path, "animate")
    # Drawn at the output's resolution and rendered once per frame for the GIF and the MP4.
    fig = Figure(figsize=(5, 5), dpi=int(dpi))
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.04, top=0.9)
    art = _GimbalArtist(ax, geo, follow=fol, view=v, bare=True)
    head = fig.suptitle("", fontsize="small")
    pace = "" if abs(speed - 1.0) < 0.005 else f"; plays at {speed:.2g}× real time"
    fig.text(
        0.5,
        0.012,
        _legend_text(v, fol) + "; floor grid 5 cm" + pace,
        ha="center",
        fontsize=6,
        color="0.3",
    )

    def draw(i: int) -> None:
        art.update(i)
        head.set_text(
            (f"{title}\n" if title else "")
            + f"t = {t[i]:5.2f} s   lock index |sin φ| = {geo.lock[i]:.2f}"
        )

    fig.canvas.draw()
    height, width = np.asarray(canvas.buffer_rgba()).shape[:2]
    outs: list[Any] = [_GifFrames(path, fps)]
    if exe is not None:
        outs.append(_Mp4Pipe(exe, path.with_suffix(".mp4"), fps, width, height))
    try:
        for i in idx:
            draw(i)
            fig.canvas.draw()
            rgba = np.asarray(canvas.buffer_rgba())
            for o in outs:
                o.add(rgba)
        for o in outs:
            o.finish()
    except BaseException:
        for o in outs:
            o.abort()
        raise
    return [path] + ([path.with_suffix(".mp4")] if exe is not None else [])
