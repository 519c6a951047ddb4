"""The domain objects of a scenario file once validated: its variants (each the arguments of one
:func:`gimbal_rs.simulate` call) and what to write."""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._validate import count, real
from ..base import Base
from ..profiles import Profile

if TYPE_CHECKING:
    from ..control import Motor
    from ..params import GimbalParams
    from .tuning import TuneSpec

__all__ = [
    "PLOT_KINDS",
    "EXPECT",
    "DEFAULT_FRAMES",
    "MAX_FRAMES",
    "MAX_STILLS",
    "OutputSpec",
    "Variant",
    "Scenario",
    "HoldSpec",
    "MapSpec",
    "DesignerSpec",
]

#: The figures a scenario may ask for in ``[output] plots`` (see :mod:`gimbal_rs.plot`).
PLOT_KINDS = (
    "angles", "rates", "direction", "camera_force", "energy", "lock", "base", "forces",
    "attitude_error", "motor_torque",
)  # fmt: skip

#: What a variant may expect: a run, or SingularMassMatrixError (a finding, not a failure).
EXPECT = ("ok", "singular")

#: An animation's frames by default, and the most a scenario or plot.animate may ask for.
DEFAULT_FRAMES = 72
MAX_FRAMES = 10_000
#: The most panels one figure of stills holds.
MAX_STILLS = 24


@dataclass(frozen=True)
class OutputSpec:
    """What a scenario writes: figure kinds, which variant to animate, still times.

    Attributes
    ----------
    plots : tuple of str
        Figure kinds from :data:`PLOT_KINDS`.
    animate : str or None
        Label of the variant to animate, or None for no animation.
    stills : tuple of float
        Times (s) of the still frames (of the animated variant); empty for none.
    frames : int
        Number of animation frames.
    oscillation : bool
        Report each variant's oscillation period and amplitude in the summary.
    csv : bool
        Also write each variant's time series as CSV (NPZ is always written).
    view : (float, float) or None
        (elevation, azimuth) in degrees of the animation's and the stills' 3D view; None for
        :data:`gimbal_rs.plot.VIEW`.
    follow : bool or None
        Centre the animation and the stills on the handle (True) or keep the view fixed in
        space (False); None lets :func:`gimbal_rs.plot.animate` choose (it follows a handle
        that travels more than half the gimbal's size).
    """

    plots: tuple[str, ...] = ("angles", "camera_force", "energy")
    animate: str | None = None
    stills: tuple[float, ...] = ()
    frames: int = DEFAULT_FRAMES
    oscillation: bool = False
    csv: bool = True
    view: tuple[float, float] | None = None
    follow: bool | None = None


@dataclass(frozen=True)
class HoldSpec:
    """A camera target to hold under each variant's base motion (:func:`gimbal_rs.holding`).

    Attributes
    ----------
    label : str
        Names the target in figures and the summary.
    orientation : (heading, elevation, roll) in rad, or None
        A fixed world orientation (:func:`gimbal_rs.camera_orientation`).
    direction : (3,) or None
        A fixed world direction of the lens instead, with ``strategy``, ``rho``, ``azimuth``.
    """

    label: str
    orientation: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    strategy: str = "level"
    rho: float = 0.0
    azimuth: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"label": self.label}
        if self.orientation is not None:
            out.update(zip(("heading", "elevation", "roll"), self.orientation, strict=True))
        else:
            out.update(direction=list(self.direction or ()), strategy=self.strategy)
            if self.strategy == "hold-rho":
                out["rho"] = self.rho
            if self.strategy == "track-aligned":
                out["azimuth"] = self.azimuth
        return out


@dataclass(frozen=True)
class MapSpec:
    """A holding-torque map (:func:`gimbal_rs.holding_torque_map`): elevation x roll grids
    (rad) at a heading (rad), on a level handle held still (the hand's mean pose)."""

    elevation: tuple[float, ...]
    roll: tuple[float, ...]
    heading: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        e, r = self.elevation, self.roll
        return {
            "elevation": [e[0], e[-1]],
            "roll": [r[0], r[-1]],
            "n": [len(e), len(r)],
            "heading": self.heading,
        }


@dataclass(frozen=True)
class DesignerSpec:
    """The designer's outputs a scenario asks for, computed for every variant that runs (its
    parameters and base): a holding-torque map and the natural frequencies, both on a level
    handle held still (the hand's mean pose; the frequencies about the rest pose found from the
    variant's start), and camera targets held under the variant's base motion.

    Attributes
    ----------
    holding_map : MapSpec or None
    holds : tuple of HoldSpec
    modes : bool
    n_out : int or None
        Samples of the holding trajectories over the variant's time span (default: its
        output grid).
    """

    holding_map: MapSpec | None = None
    holds: tuple[HoldSpec, ...] = ()
    modes: bool = False
    n_out: int | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"modes": self.modes}
        if self.n_out is not None:
            out["n_out"] = self.n_out
        if self.holding_map is not None:
            out["holding_map"] = self.holding_map.to_dict()
        if self.holds:
            out["hold"] = [h.to_dict() for h in self.holds]
        return out


@dataclass(frozen=True, eq=False)
class Variant:
    """One fully resolved run of a scenario: the arguments of :func:`gimbal_rs.simulate`.

    Attributes
    ----------
    label : str
        Unique name within the scenario (legends, file names).
    params : GimbalParams
        The gimbal's parameters.
    base : Base
        The base mode (fixed, force-driven or prescribed).
    q0, qd0 : ndarray, shape (k,)
        Initial joint angles (rad) and rates (rad/s); x (m, m/s) last in the force-driven mode.
    t_eval : ndarray, shape (n,)
        The output grid (s); ``t_span`` is its first and last value.
    solver : dict
        Keyword options passed to ``simulate`` (rtol, atol, ..., method).
    expect : str
        ``"ok"`` or ``"singular"`` (the run must raise SingularMassMatrixError: it is a finding).
    description : str
        Free text for the summary.
    config : dict
        The resolved variant as plain TOML-ready data (SI units, radians).
    torques : tuple of 3 Profile, or None
        Joint torques on rho, phi, psi (N m), or None for none.
    motors : list of 3 control.Motor or None, or None
        The joints' motors (``[motors]``), or None with the motors off.
    controller : control.Controller or None
        The controller (``[controller]``), or None.
    """

    label: str
    params: GimbalParams
    base: Base
    q0: NDArray[np.float64]
    qd0: NDArray[np.float64]
    t_eval: NDArray[np.float64]
    solver: dict[str, float | int | str]
    expect: str
    description: str
    config: dict[str, Any]
    torques: tuple[Profile, Profile, Profile] | None = None
    motors: list[Motor | None] | None = None
    controller: Any = None  # a Controller or None (Any: control.tune takes an AttitudeController)

    @property
    def t_span(self) -> tuple[float, float]:
        return float(self.t_eval[0]), float(self.t_eval[-1])

    def simulate_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`gimbal_rs.simulate` after ``(params, q0, qd0,
        t_span)``."""
        kw: dict[str, Any] = {"base": self.base, "t_eval": self.t_eval, **self.solver}
        if self.torques is not None:
            kw["torques"] = self.torques
        if self.motors is not None:
            kw["motors"] = self.motors
        if self.controller is not None:
            kw["controller"] = self.controller
        return kw


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario file: its variants and what to write.

    Attributes
    ----------
    name, title, description : str
        Identification and free text for the summary.
    source : str
        The file it came from (``builtin:NAME`` for a shipped one).
    variants : tuple of Variant
    output : OutputSpec
    designer : DesignerSpec or None
        The designer's outputs (``[designer]``), or None.
    tune : TuneSpec or None
        The tuned controllers (``[tune]``, :mod:`gimbal_rs.studies.tuning`), or None.
    """

    name: str
    title: str
    description: str
    source: str
    variants: tuple[Variant, ...]
    output: OutputSpec
    designer: DesignerSpec | None = None
    tune: TuneSpec | None = None

    def resolved(self) -> dict[str, Any]:
        """The scenario with every variant fully spelled out (SI units, radians): loading it
        again gives the same runs."""
        out: dict[str, Any] = {"name": self.name, "title": self.title}
        if self.description:
            out["description"] = self.description
        out["angle_unit"] = "rad"
        o = self.output
        out["output"] = {
            "plots": list(o.plots),
            "frames": o.frames,
            "oscillation": o.oscillation,
            "csv": o.csv,
        }
        if o.animate is not None:
            out["output"]["animate"] = o.animate
        if o.stills:
            out["output"]["stills"] = list(o.stills)
        if o.view is not None:
            out["output"]["view"] = list(o.view)
        if o.follow is not None:
            out["output"]["follow"] = o.follow
        if self.designer is not None:
            out["designer"] = self.designer.to_dict()
        if self.tune is not None:
            out["tune"] = self.tune.to_dict()
        out["variant"] = [copy.deepcopy(v.config) for v in self.variants]
        return out

    def with_horizon(self, t_end: float | None = None, frames: int | None = None) -> Scenario:
        """A copy with a shorter time span (the grid keeps its spacing; a tune's runs too) and/or
        fewer frames: for quick checks and tests. ``frames`` is checked as a file's ``[output]
        frames`` is (2 to :data:`MAX_FRAMES`), never clamped."""
        variants, tune = self.variants, self.tune
        if t_end is not None:
            t_end = real(f"{self.source}: t_end override", t_end, lo=0.0, strict=True)
            variants = tuple(_shortened(v, t_end) for v in variants)
            tune = None if tune is None else tune.with_horizon(t_end)
        if frames is not None:
            frames = count(f"{self.source}: frames override", frames, lo=2, hi=MAX_FRAMES)
        out = self.output
        tmax = max(v.t_span[1] for v in variants)
        out = replace(
            out,
            stills=tuple(s for s in out.stills if s <= tmax),
            frames=out.frames if frames is None else frames,
        )
        return replace(self, variants=variants, output=out, tune=tune)


def _shortened(v: Variant, t_end: float) -> Variant:
    t = v.t_eval
    if t_end >= t[-1]:
        return v
    keep = t[t <= t[0] + t_end]
    if keep.size < 2:
        keep = np.linspace(t[0], t[0] + t_end, 2)
    cfg = copy.deepcopy(v.config)
    cfg["time"] = {"t_start": float(keep[0]), "t_end": float(keep[-1]), "n_out": int(keep.size)}
    return replace(v, t_eval=np.linspace(keep[0], keep[-1], keep.size), config=cfg)
