"""Monte Carlo studies of a hand-held gimbal: many runs in the Rust core, reproducible per sample.

The question a gimbal designer asks: held by a real hand, how much does the camera move, and how
does that change with balance, damping and arm geometry? :func:`monte_carlo` answers it with
thousands of runs, each with its own hand motion, its own uncertain parameters and its own start.

Reproducibility
    Every random quantity of sample ``i`` comes from its own ChaCha8 stream keyed by
    ``(seed, what it is for)`` and numbered ``i``: sample ``i`` is the same whatever ``n``, the
    chunking, the thread count, a Dask cluster or the machine. Two designs run with the same seed
    see the same hand motions (common random numbers), which makes their comparison sharp.

Hand motion (:class:`DisturbanceModel`)
    Prescribed 6-DOF base motion built from band-limited components, each a sum of sines with
    random frequencies in its band, random phases and random amplitudes: position, velocity and
    acceleration are exact and smooth. An amplitude is the sum of the component's term
    amplitudes on one channel (displacement in m or rad, or acceleration in m/s^2 or rad/s^2), a
    bound on that channel's peak that long runs approach. The default components:

    ``tremor``
        Physiological tremor, 6-12 Hz, on the three translations; peak acceleration triangular on
        0.0015-0.035 g with its mode at 0.01 g. Physiological hand tremor has its dominant
        frequency at about 8-12 Hz with a mechanical-reflex component near 6-8 Hz (Elble &
        Koller, *Tremor*, Johns Hopkins, 1990; Raethjen et al., "Determinants of physiologic
        tremor in a large normal population", Clin. Neurophysiol. 111 (2000) 1825-1837); the
        amplitude range and mode are the figures this project's issue adopts for hand-held
        cameras, of the order measured by accelerometers on the hand in those studies.
    ``hold``
        Holding and shutter-press motion, 2-4 Hz, 0.1-0.5 degrees on roll, pitch and yaw: the
        band in which hand-held camera shake has most of its angular energy and which optical
        image stabilisers are designed for (the CIPA DC-011 image-stabilisation test standard
        models hand shake by measured angular waveforms concentrated below about 10 Hz; see also
        Xiao, Silverstein & Farrell, "Camera-motion and effective spatial resolution", ICIS 2006).
    ``walking``
        The gait: a fundamental of 1.7-2.2 Hz (the step frequency of walking; Hirasaki et al.,
        "Effects of walking velocity on vertical head and body movements during locomotion", Exp.
        Brain Res. 127 (1999) 117-130; Pozzo, Berthoz & Lefort, Exp. Brain Res. 82 (1990) 97-106)
        with its 2nd and 3rd harmonics at 0.25 and 0.1 relative amplitude, as a vertical bob of
        1-2.5 cm amplitude (2-5 cm peak to peak, the head's vertical excursion at ordinary
        walking speeds in those studies).
    ``rotation``
        Slow rotations of the hand, 0.1-1 Hz, 1-4 degrees on roll, pitch and yaw (the operator
        re-aiming and drifting).

    Every component's band, number of terms, amplitude law and channels are configurable; a
    recorded motion table (CSV of t, px, py, pz, roll, pitch, yaw) can be played instead, or
    under the components, through C2 splines (:func:`recorded_motion`).

Start and damping
    By default each sample starts at rest in its static equilibrium (:func:`gimbal_rs.equilibrium`)
    for the handle's pose at t = 0, with the joint damping of unpowered motors,
    :data:`UNPOWERED_DAMPING` = 0.002 N m s/rad per joint. That figure: an unpowered gimbal motor
    (a 28xx-size hollow-shaft BLDC, Kt about 0.1 N m/A, winding resistance about 10 ohm) whose
    driver shorts its phases brakes at Kt^2/R, about 0.001 N m s/rad; the two small ball
    bearings' friction, a few 1e-4 N m, is equivalent near 1 rad/s to a few 1e-4 N m s/rad more.
    With the camera's 0.005-0.01 kg m^2 about a joint this gives decay times of a few seconds,
    light damping as an unpowered gimbal shows when nudged. Released from an arbitrary pose
    without damping, the unbalanced gimbal tumbles instead, and a study then measures the release
    of potential energy, not the hand: possible (``initial=Initial(mode="given", ...)``,
    ``damping=None``), not the default.

Statistics per sample (computed in Rust while integrating; memory O(n))
    ``camera_deviation_max`` (rad, the largest angle between the camera's direction and its
    initial direction), ``camera_rotation_max`` (rad, the same for its whole orientation),
    ``camera_rate_rms`` (rad/s, RMS of its inertial angular velocity, time-weighted),
    ``handle_rotation_max``, ``handle_rate_rms`` (the same for the handle), ``f_cam_peak`` (N,
    largest force on the camera), ``excursion_rho/phi/psi`` (rad, largest joint excursions from
    the start), ``lock_index_min`` (smallest |sin phi|), ``energy_change_max`` (J, on still bases
    only), the integrator's ``nfev``, ``n_accepted``, ``n_rejected``, and ``status`` with its
    ``message``. They are taken at every accepted step (``stats_at="steps"``, free) or at the
    output times (``stats_at="t_eval"``). These motions can be chaotic: compare results as
    statistics, never sample by sample against another integrator.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from .base import Base, FixedBase
from .errors import GimbalError, InvalidParameterError
from .params import GimbalParams

__all__ = [
    "CHANNELS",
    "UNPOWERED_DAMPING",
    "STATUS",
    "Distribution",
    "normal",
    "uniform",
    "truncnormal",
    "lognormal",
    "triangular",
    "choice",
    "fixed",
    "as_distribution",
    "Component",
    "DisturbanceModel",
    "recorded_motion",
    "Initial",
    "MonteCarloResult",
    "MonteCarloInterrupted",
    "monte_carlo",
    "run_batch",
    "load_parquet",
    "param_index",
]

#: The base-motion channels, in the order the core takes them (MODEL.md's 6-DOF convention).
CHANNELS = ("px", "py", "pz", "roll", "pitch", "yaw")
#: Viscous joint damping of unpowered gimbal motors, N m s/rad (see the module docs).
UNPOWERED_DAMPING = 0.002
#: Sample status codes.
STATUS = {
    "success": 0,
    "integration_failed": -1,
    "model_error": -2,
    "not_run": -3,
    "internal_error": -4,
}
_G = 9.81
_DEG = math.pi / 180.0
FloatArray = NDArray[np.float64]


def _key(name: str) -> int:
    """FNV-1a 64 of ``name``: the stream key (the same function as the core's ``key_of``)."""
    h = 0xCBF29CE484222325
    for b in name.encode():
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


# -- distributions -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    """The law of one scalar. Build with :func:`normal`, :func:`uniform`, :func:`truncnormal`,
    :func:`lognormal`, :func:`triangular`, :func:`choice` or :func:`fixed`."""

    kind: str
    args: tuple[float, ...]

    def spec(self) -> tuple[str, list[float]]:
        return (self.kind, [float(a) for a in self.args])

    @property
    def is_fixed(self) -> bool:
        return self.kind == "fixed"

    def to_dict(self) -> dict[str, Any]:
        names = _DIST_ARGS.get(self.kind)
        if names is None:
            return {"dist": self.kind, "values": list(self.args)}
        return {"dist": self.kind, **dict(zip(names, self.args, strict=True))}


_DIST_ARGS = {
    "fixed": ("value",),
    "uniform": ("low", "high"),
    "normal": ("mean", "sd"),
    "truncnormal": ("mean", "sd", "low", "high"),
    "lognormal": ("mu", "sigma"),
    "triangular": ("low", "mode", "high"),
}


def _check(d: Distribution, what: str = "distribution") -> Distribution:
    # The core validates the same rules; checking here names the config key early.
    try:
        _core.mc_study({**_minimal_spec(), "vary": [(0, 1, what, d.spec())]}, 0, 0, 0, threads=1)
    except InvalidParameterError as e:
        raise InvalidParameterError(str(e)) from None
    return d


def fixed(value: float) -> Distribution:
    return Distribution("fixed", (float(value),))


def uniform(low: float, high: float) -> Distribution:
    return _check(Distribution("uniform", (float(low), float(high))))


def normal(mean: float, sd: float) -> Distribution:
    return _check(Distribution("normal", (float(mean), float(sd))))


def truncnormal(
    mean: float, sd: float, low: float = -math.inf, high: float = math.inf
) -> Distribution:
    """Normal(mean, sd) restricted to [low, high]."""
    return _check(Distribution("truncnormal", (float(mean), float(sd), float(low), float(high))))


def lognormal(median: float, sigma: float) -> Distribution:
    """exp(N(log(median), sigma)): positive, with the given median."""
    if not median > 0:
        raise InvalidParameterError(f"lognormal: median = {median!r} must be > 0")
    return _check(Distribution("lognormal", (math.log(median), float(sigma))))


def triangular(low: float, mode: float, high: float) -> Distribution:
    return _check(Distribution("triangular", (float(low), float(mode), float(high))))


def choice(values: Sequence[float]) -> Distribution:
    """One of ``values``, each equally likely."""
    return _check(Distribution("choice", tuple(float(v) for v in values)))


def as_distribution(value: object, name: str = "value") -> Distribution:
    """A distribution from a number (fixed), a :class:`Distribution`, or a config table such as
    ``{dist = "normal", mean = 0.8, sd = 0.05}`` / ``{dist = "choice", values = [...]}``."""
    if isinstance(value, Distribution):
        return value
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return fixed(float(value))
    if isinstance(value, Mapping):
        kind = value.get("dist")
        if kind == "choice":
            extra = set(value) - {"dist", "values"}
            if extra or "values" not in value:
                raise InvalidParameterError(
                    f"{name}: a choice takes `values` only, got {dict(value)}"
                )
            return _named(choice, name, value["values"])
        if kind == "lognormal" and "median" in value:
            return _named(lognormal, name, value["median"], value.get("sigma", math.nan))
        if kind not in _DIST_ARGS:
            raise InvalidParameterError(
                f"{name}: unknown distribution {kind!r}; expected one of "
                f"{', '.join([*_DIST_ARGS, 'choice'])} (as `dist = ...`)"
            )
        names = _DIST_ARGS[kind]
        extra = set(value) - {"dist", *names}
        optional = {"low": -math.inf, "high": math.inf} if kind == "truncnormal" else {}
        missing = [n for n in names if n not in value and n not in optional]
        if extra or missing:
            raise InvalidParameterError(
                f"{name}: a {kind} distribution takes {', '.join(names)}; "
                + (f"unknown {sorted(extra)}" if extra else f"missing {missing}")
            )
        args = tuple(float(value.get(n, optional.get(n, math.nan))) for n in names)
        return _named(lambda *a: _check(Distribution(kind, a), name), name, *args)
    raise InvalidParameterError(
        f"{name}: expected a number or a distribution table (e.g. {{dist = 'normal', mean = 0.8, "
        f"sd = 0.05}}), got {value!r}"
    )


def _named(fn: Callable[..., Distribution], name: str, *args: Any) -> Distribution:
    try:
        return fn(*args)
    except InvalidParameterError as e:
        raise InvalidParameterError(f"{name}: {e}") from None
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"{name}: {e}") from None


# -- the hand's motion ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Component:
    """One band-limited component of the hand's motion.

    ``kind`` is ``"band"`` (``terms`` sines, frequencies uniform in ``band`` Hz, random weights),
    ``"harmonics"`` (a ``fundamental`` drawn once per sample, shared by the channels, and its
    ``harmonics`` as (multiple, relative amplitude) pairs) or ``"constant"`` (an offset, e.g. a
    mean tilt). ``amplitude`` is drawn independently per channel; ``quantity`` says whether it is
    a displacement (m, rad) or an acceleration (m/s^2, rad/s^2) bound.
    """

    name: str
    channels: tuple[str, ...]
    amplitude: Distribution
    kind: str = "band"
    band: tuple[float, float] = (1.0, 2.0)
    terms: int = 3
    fundamental: Distribution | None = None
    harmonics: tuple[tuple[float, float], ...] = ((1.0, 1.0),)
    quantity: str = "displacement"

    def __post_init__(self) -> None:
        where = f"disturbance.{self.name}"
        chans = (self.channels,) if isinstance(self.channels, str) else tuple(self.channels)
        bad = [c for c in chans if c not in CHANNELS]
        if bad or not chans:
            raise InvalidParameterError(
                f"{where}.channels = {list(chans)}: expected names from {', '.join(CHANNELS)}"
            )
        object.__setattr__(self, "channels", chans)
        if self.kind not in ("band", "harmonics", "constant"):
            raise InvalidParameterError(
                f"{where}.kind = {self.kind!r}: expected 'band', 'harmonics' or 'constant'"
            )
        if self.quantity not in ("displacement", "acceleration"):
            raise InvalidParameterError(
                f"{where}.quantity = {self.quantity!r}: expected 'displacement' or 'acceleration'"
            )
        object.__setattr__(self, "amplitude", as_distribution(self.amplitude, f"{where}.amplitude"))
        lo, hi = (float(x) for x in self.band)
        if self.kind == "band" and not (0 < lo <= hi < math.inf):
            raise InvalidParameterError(f"{where}.band = [{lo}, {hi}]: needs 0 < low <= high (Hz)")
        object.__setattr__(self, "band", (lo, hi))
        if self.kind == "band" and not (isinstance(self.terms, int) and 1 <= self.terms <= 64):
            raise InvalidParameterError(f"{where}.terms = {self.terms!r}: expected 1..64")
        if self.kind == "harmonics":
            if self.fundamental is None:
                raise InvalidParameterError(f"{where}: a harmonics component needs `fundamental`")
            object.__setattr__(
                self, "fundamental", as_distribution(self.fundamental, f"{where}.fundamental")
            )
            hs = tuple((float(m), float(r)) for m, r in self.harmonics)
            if not hs or any(not (m > 0 and r >= 0) for m, r in hs) or sum(r for _, r in hs) <= 0:
                raise InvalidParameterError(
                    f"{where}.harmonics = {self.harmonics!r}: give [multiple > 0, relative "
                    "amplitude >= 0] pairs, not all zero"
                )
            object.__setattr__(self, "harmonics", hs)

    def spec(self) -> dict[str, Any]:
        if self.kind == "band":
            freq = ("band", [self.band[0], self.band[1], float(self.terms)])
        elif self.kind == "harmonics":
            freq = ("harmonics", [x for mr in self.harmonics for x in mr])
        else:
            freq = ("constant", [])
        return {
            "name": self.name,
            "key": _key(f"disturbance.{self.name}"),
            "channels": [CHANNELS.index(c) for c in self.channels],
            "freq": freq,
            "fundamental": (self.fundamental or fixed(0.0)).spec(),
            "amplitude": self.amplitude.spec(),
            "quantity": self.quantity,
        }

    def scaled(self, k: float) -> Component:
        """The same component with its amplitude law scaled by ``k``."""
        return replace(self, amplitude=_scale(self.amplitude, k))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "channels": list(self.channels),
            "kind": self.kind,
            "amplitude": self.amplitude.to_dict(),
            "quantity": self.quantity,
        }
        if self.kind == "band":
            d.update(band=list(self.band), terms=self.terms)
        if self.kind == "harmonics":
            assert self.fundamental is not None
            d.update(
                fundamental=self.fundamental.to_dict(), harmonics=[list(h) for h in self.harmonics]
            )
        return d


def _scale(d: Distribution, k: float) -> Distribution:
    if d.kind == "lognormal":
        return Distribution("lognormal", (d.args[0] + math.log(k), d.args[1]))
    if d.kind == "normal":
        return Distribution("normal", (d.args[0] * k, d.args[1] * abs(k)))
    if d.kind == "truncnormal":
        m, s, lo, hi = d.args
        lo2, hi2 = sorted((lo * k, hi * k))
        return Distribution("truncnormal", (m * k, s * abs(k), lo2, hi2))
    if d.kind == "choice":
        return Distribution("choice", tuple(a * k for a in d.args))
    if d.kind in ("uniform", "triangular") and k < 0:
        return Distribution(d.kind, tuple(sorted(a * k for a in d.args)))
    return Distribution(d.kind, tuple(a * k for a in d.args))


def _default_components() -> tuple[Component, ...]:
    return (
        Component(
            "tremor",
            ("px", "py", "pz"),
            triangular(0.0015 * _G, 0.01 * _G, 0.035 * _G),
            band=(6.0, 12.0),
            terms=3,
            quantity="acceleration",
        ),
        Component(
            "hold",
            ("roll", "pitch", "yaw"),
            uniform(0.1 * _DEG, 0.5 * _DEG),
            band=(2.0, 4.0),
            terms=3,
        ),
        Component(
            "walking",
            ("pz",),
            uniform(0.01, 0.025),
            kind="harmonics",
            fundamental=uniform(1.7, 2.2),
            harmonics=((1.0, 1.0), (2.0, 0.25), (3.0, 0.1)),
        ),
        Component(
            "rotation",
            ("roll", "pitch", "yaw"),
            uniform(1.0 * _DEG, 4.0 * _DEG),
            band=(0.1, 1.0),
            terms=2,
        ),
    )


@dataclass(frozen=True)
class DisturbanceModel:
    """The hand's motion: components (see the module docs) and an optional recorded table.

    ``DisturbanceModel.default()`` is tremor + holding/shutter + walking + slow rotations;
    ``.standing()`` drops walking; ``.none()`` holds the handle still.
    """

    components: tuple[Component, ...] = field(default_factory=_default_components)
    recorded: tuple[Any, ...] | None = None

    def __post_init__(self) -> None:
        comps = tuple(self.components)
        names = [c.name for c in comps]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"disturbance: component names must be unique: {names}")
        object.__setattr__(self, "components", comps)
        if self.recorded is not None and len(self.recorded) != 6:
            raise InvalidParameterError("disturbance.recorded: expected 6 channel profiles")

    @classmethod
    def default(cls) -> DisturbanceModel:
        return cls()

    @classmethod
    def standing(cls) -> DisturbanceModel:
        return cls().without("walking")

    @classmethod
    def none(cls) -> DisturbanceModel:
        return cls(components=())

    def without(self, *names: str) -> DisturbanceModel:
        unknown = set(names) - {c.name for c in self.components}
        if unknown:
            raise InvalidParameterError(f"disturbance: no component {sorted(unknown)}")
        return replace(self, components=tuple(c for c in self.components if c.name not in names))

    def with_component(self, comp: Component) -> DisturbanceModel:
        """Add ``comp``, or replace the component of the same name."""
        rest = tuple(c for c in self.components if c.name != comp.name)
        return replace(self, components=(*rest, comp))

    def scaled(self, k: float) -> DisturbanceModel:
        """Every component's amplitude scaled by ``k`` (the recorded motion is kept)."""
        return replace(self, components=tuple(c.scaled(k) for c in self.components))

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def spec(self) -> tuple[list[dict[str, Any]], list[Any] | None]:
        rec = None if self.recorded is None else [p.spec() for p in self.recorded]
        return [c.spec() for c in self.components], rec

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {c.name: c.to_dict() for c in self.components}
        if self.recorded is not None:
            d["recorded"] = "(table)"
        return d


def recorded_motion(source: str | Path | ArrayLike, *, angle_unit: str = "rad") -> tuple[Any, ...]:
    """Six spline profiles (px, py, pz, roll, pitch, yaw) from a recorded motion table: a CSV
    file with a header ``t, px, py, pz, roll, pitch, yaw`` (m, and rad or deg per
    ``angle_unit``), or an array (m, 7) in that column order. Pass the result as
    ``DisturbanceModel(recorded=...)`` (with ``components=()`` to play it alone)."""
    from . import profiles

    if isinstance(source, (str, Path)):
        try:
            data = np.genfromtxt(source, delimiter=",", names=True, dtype=np.float64)
        except (OSError, ValueError) as e:
            raise InvalidParameterError(f"recorded motion {source}: {e}") from None
        names = data.dtype.names or ()
        missing = [c for c in ("t", *CHANNELS) if c not in names]
        if missing:
            raise InvalidParameterError(
                f"recorded motion {source}: missing column(s) {missing}; the header must name "
                f"t, {', '.join(CHANNELS)}"
            )
        cols: Any = data  # a structured array, indexed by column name
        table = np.stack([np.atleast_1d(cols[c]) for c in ("t", *CHANNELS)], axis=1)
    else:
        table = np.asarray(source, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] != 7:
            raise InvalidParameterError(
                f"recorded motion: expected an array (m, 7) of t, {', '.join(CHANNELS)}; got "
                f"shape {table.shape}"
            )
    if angle_unit not in ("rad", "deg"):
        raise InvalidParameterError(f"angle_unit = {angle_unit!r}: expected 'rad' or 'deg'")
    k = _DEG if angle_unit == "deg" else 1.0
    t = table[:, 0]
    return tuple(profiles.spline(t, table[:, 1 + j] * (k if j >= 3 else 1.0)) for j in range(6))


# -- parameters and initial state ----------------------------------------------------------------
_SCALARS = ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0")
_ARRAYS = {
    "camera_offset": (12, (3,)),
    "I2": (15, (3, 3)),
    "I3": (24, (3, 3)),
    "Ic": (33, (3, 3)),
    "damping": (42, (3,)),
}
_AXES = {"x": 0, "y": 1, "z": 2, "rho": 0, "phi": 1, "psi": 2}


def param_index(name: str) -> int:
    """Index of a parameter in the flat layout: ``"mc"``, ``"camera_offset[0]"`` (or
    ``"camera_offset.x"``), ``"damping[1]"`` (or ``"damping.phi"``), ``"Ic[2,2]"``."""
    if name in _SCALARS:
        return _SCALARS.index(name)
    base, _, rest = name.replace("]", "").replace("[", ".").partition(".")
    if base in _ARRAYS and rest:
        off, shape = _ARRAYS[base]
        parts = [p.strip() for p in rest.replace(",", ".").split(".") if p.strip()]
        try:
            idx = [_AXES[p] if p in _AXES else int(p) for p in parts]
        except ValueError:
            idx = []
        if len(idx) == len(shape) and all(0 <= i < n for i, n in zip(idx, shape, strict=True)):
            return off + (idx[0] if len(idx) == 1 else idx[0] * 3 + idx[1])
    raise InvalidParameterError(
        f"vary: unknown parameter {name!r}; expected one of {', '.join(_SCALARS)}, "
        "camera_offset[i], damping[i] (or .x/.y/.z, .rho/.phi/.psi), I2[i,j], I3[i,j], Ic[i,j]"
    )


@dataclass(frozen=True)
class Initial:
    """How each sample starts.

    ``mode="equilibrium"`` (default): at the static equilibrium for the handle's pose at t = 0,
    found from ``guess`` (see :func:`gimbal_rs.equilibrium`), plus ``q`` as offsets (numbers or
    distributions, rad). ``mode="given"``: ``q`` are the angles themselves. ``qd`` are the
    initial joint rates (rad/s, relative to the handle) in both modes.
    """

    mode: str = "equilibrium"
    guess: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q: tuple[Any, Any, Any] = (0.0, 0.0, 0.0)
    qd: tuple[Any, Any, Any] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.mode not in ("equilibrium", "given"):
            raise InvalidParameterError(
                f"initial.mode = {self.mode!r}: expected 'equilibrium' or 'given'"
            )
        for f in ("guess", "q", "qd"):
            v = getattr(self, f)
            if isinstance(v, Mapping):
                unknown = set(v) - {"rho", "phi", "psi"}
                if unknown:
                    raise InvalidParameterError(f"initial.{f}: unknown angle(s) {sorted(unknown)}")
                v = [v.get(a, 0.0) for a in ("rho", "phi", "psi")]
            if isinstance(v, (str, bytes)) or len(v) != 3:
                raise InvalidParameterError(f"initial.{f}: expected 3 values (rho, phi, psi)")
            object.__setattr__(self, f, tuple(v))
        object.__setattr__(self, "guess", tuple(float(x) for x in self.guess))
        for f in ("q", "qd"):
            ds = tuple(
                as_distribution(x, f"initial.{f}[{a}]")
                for x, a in zip(getattr(self, f), ("rho", "phi", "psi"), strict=True)
            )
            object.__setattr__(self, f, ds)

    def spec(self) -> dict[str, Any]:
        return {
            "equilibrium": self.mode == "equilibrium",
            "guess": list(self.guess),
            "q": [d.spec() for d in self.q],
            "qd": [d.spec() for d in self.qd],
        }


def _minimal_spec() -> dict[str, Any]:
    return {
        "params": GimbalParams.balanced().to_array().tolist(),
        "vary": [],
        "components": [],
        "recorded": None,
        "initial": Initial(mode="given").spec(),
        **_job(1.0, None, "steps", False, 1e-6, 1e-9, None, math.inf, 1_000_000),
    }


def _job(
    t_end: float,
    t_eval: FloatArray | None,
    stats_at: str,
    record: bool,
    rtol: float,
    atol: float | ArrayLike,
    first_step: float | None,
    max_step: float,
    max_steps: int,
    engine: str = "lanes",
) -> dict[str, Any]:
    if engine not in ("lanes", "scalar"):
        raise InvalidParameterError(f"engine = {engine!r}: expected 'lanes' or 'scalar'")
    return {
        "engine": engine,
        "t0": 0.0,
        "t1": float(t_end),
        "t_eval": None if t_eval is None else [float(x) for x in t_eval],
        "stats_at": stats_at,
        "record": bool(record),
        "rtol": float(rtol),
        "atol": [float(a) for a in np.atleast_1d(np.asarray(atol, dtype=np.float64))],
        "first_step": None if first_step is None else float(first_step),
        "max_step": float(max_step),
        "max_steps": int(max_steps),
    }


# -- results -------------------------------------------------------------------------------------
class MonteCarloInterrupted(KeyboardInterrupt):
    """Ctrl-C (or a progress callback's KeyboardInterrupt) stopped a batch; ``.result`` holds
    every sample that finished (the others have status ``not_run``)."""

    def __init__(self, result: MonteCarloResult):
        done = int(np.sum(result.table["status"] != STATUS["not_run"]))
        super().__init__(f"Monte Carlo interrupted: {done} of {len(result)} samples finished")
        self.result = result


_INT_COLS = ("sample", "status", "nfev", "n_accepted", "n_rejected")


@dataclass(eq=False)
class MonteCarloResult:
    """A batch's results: one row per sample.

    ``table`` is a dict of equal-length numpy arrays: ``sample``, ``status``, ``message``, the
    statistics (module docs), ``isolation`` (camera_rotation_max / handle_rotation_max), the
    integrator counters, the initial state ``q0_rho`` ... ``qd0_psi`` and the drawn parameters
    (``param.<name>``). ``trajectories`` (n, len(t_eval), k) with columns
    ``trajectory_names`` when asked for.
    """

    table: dict[str, NDArray[Any]]
    meta: dict[str, Any] = field(default_factory=dict)
    trajectories: FloatArray | None = None
    trajectory_names: tuple[str, ...] = ()
    t_eval: FloatArray | None = None
    interrupted: bool = False

    def __len__(self) -> int:
        return len(self.table["sample"])

    def __repr__(self) -> str:
        ok = int(np.sum(self.ok))
        traj = "" if self.trajectories is None else f", trajectories {self.trajectories.shape}"
        return (
            f"MonteCarloResult({self.meta.get('label', 'monte carlo')!r}: {len(self)} samples, "
            f"{ok} succeeded, seed {self.meta.get('seed')}{traj}"
            f"{', interrupted' if self.interrupted else ''})"
        )

    def __getitem__(self, column: str) -> NDArray[Any]:
        return self.table[column]

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.table)

    @property
    def ok(self) -> NDArray[np.bool_]:
        """Mask of the samples that succeeded."""
        return self.table["status"] == 0

    @property
    def failed(self) -> dict[int, str]:
        """{sample: message} of the samples that failed (not those left unrun)."""
        st = self.table["status"]
        bad = (st != 0) & (st != STATUS["not_run"])
        return {
            int(i): str(m)
            for i, m in zip(self.table["sample"][bad], self.table["message"][bad], strict=True)
        }

    def percentiles(self, column: str, q: Sequence[float] = (5, 50, 95)) -> FloatArray:
        """Percentiles of a statistic over the successful samples."""
        v = np.asarray(self.table[column], dtype=np.float64)[self.ok]
        return np.percentile(v, q) if v.size else np.full(len(q), np.nan)

    def summary(
        self, columns: Sequence[str] | None = None, q: Sequence[float] = (5, 50, 95)
    ) -> dict[str, dict[str, float]]:
        """{column: {"mean": .., "p5": .., "p50": .., "p95": ..}} over the successful samples."""
        cols = columns or [c for c in _STAT_COLUMNS if c in self.table]
        out = {}
        for c in cols:
            v = np.asarray(self.table[c], dtype=np.float64)[self.ok]
            row = {"mean": float(v.mean()) if v.size else math.nan}
            row.update(
                {f"p{g:g}": float(x) for g, x in zip(q, self.percentiles(c, q), strict=True)}
            )
            out[c] = row
        return out

    def to_structured(self) -> NDArray[Any]:
        """The table as a numpy structured array (messages as fixed-width strings)."""
        dtypes: list[tuple[str, Any]] = []
        for k, v in self.table.items():
            if v.dtype.kind in "OU":
                width = max(1, max((len(str(s)) for s in v), default=1))
                dtypes.append((k, f"U{width}"))
            else:
                dtypes.append((k, v.dtype))
        out = np.empty(len(self), dtype=dtypes)
        for k, v in self.table.items():
            out[k] = v
        return out

    def to_pandas(self) -> Any:
        """The table as a pandas DataFrame (needs pandas: ``pip install gimbal_rs[mc]``)."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is in the mc extra
            raise GimbalError("to_pandas needs pandas: pip install 'gimbal_rs[mc]'") from None
        df = pd.DataFrame({k: v for k, v in self.table.items()})
        df.attrs["gimbal_rs"] = self.meta
        return df

    def save_parquet(self, path: str | Path) -> Path:
        """Write the table (and the study's metadata) to a Parquet file (needs pyarrow).
        Trajectories are not written: save them with ``np.save``."""
        pa, pq = _pyarrow()
        cols = {
            k: pa.array(v.tolist() if v.dtype.kind == "O" else v) for k, v in self.table.items()
        }
        meta = {**self.meta, "interrupted": self.interrupted}
        table = pa.table(cols).replace_schema_metadata(
            {b"gimbal_rs": json.dumps(meta, default=_jsonable).encode()}
        )
        p = Path(path)
        pq.write_table(table, p)
        return p


def _jsonable(o: object) -> object:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer, np.floating)):
        return o.item()
    return str(o)


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is in the mc extra
        raise GimbalError("Parquet files need pyarrow: pip install 'gimbal_rs[mc]'") from None
    return pa, pq


def load_parquet(path: str | Path) -> MonteCarloResult:
    """Read a table written by :meth:`MonteCarloResult.save_parquet`."""
    _, pq = _pyarrow()
    t = pq.read_table(Path(path))
    md = t.schema.metadata or {}
    meta = json.loads(md.get(b"gimbal_rs", b"{}"))
    interrupted = bool(meta.pop("interrupted", False))
    table: dict[str, NDArray[Any]] = {}
    for name in t.column_names:
        col = t.column(name)
        if name == "message":
            table[name] = np.array(col.to_pylist(), dtype=object)
        else:
            table[name] = col.to_numpy()
    return MonteCarloResult(table=table, meta=meta, interrupted=interrupted)


_STAT_COLUMNS = (
    "camera_deviation_max",
    "camera_rotation_max",
    "camera_rate_rms",
    "handle_rotation_max",
    "handle_rate_rms",
    "isolation",
    "f_cam_peak",
    "excursion_rho",
    "excursion_phi",
    "excursion_psi",
    "lock_index_min",
    "energy_change_max",
)


def _merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in (
        "index",
        "status",
        "t_final",
        "nfev",
        "n_accepted",
        "n_rejected",
        "stats",
        "q0",
        "qd0",
        "drawn",
    ):
        out[k] = np.concatenate([p[k] for p in parts], axis=0)
    out["message"] = [m for p in parts for m in p["message"]]
    tr = [p["trajectory"] for p in parts]
    out["trajectory"] = None if any(t is None for t in tr) else np.concatenate(tr, axis=0)
    out["stat_names"] = parts[0]["stat_names"]
    out["trajectory_names"] = parts[0]["trajectory_names"]
    out["interrupted"] = any(p["interrupted"] for p in parts)
    return out


def _table(raw: dict[str, Any], drawn_names: Sequence[str]) -> dict[str, NDArray[Any]]:
    t: dict[str, NDArray[Any]] = {
        "sample": np.asarray(raw["index"], dtype=np.int64),
        "status": np.asarray(raw["status"], dtype=np.int32),
        "message": np.array(raw["message"], dtype=object),
    }
    stats = raw["stats"]
    for j, name in enumerate(raw["stat_names"]):
        t[name] = stats[:, j].copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        t["isolation"] = t["camera_rotation_max"] / t["handle_rotation_max"]
    for k in ("t_final",):
        t[k] = np.asarray(raw[k], dtype=np.float64)
    for k in ("nfev", "n_accepted", "n_rejected"):
        t[k] = np.asarray(raw[k], dtype=np.int64)
    for j, a in enumerate(("rho", "phi", "psi")):
        t[f"q0_{a}"] = raw["q0"][:, j].copy()
    for j, a in enumerate(("rho", "phi", "psi")):
        t[f"qd0_{a}"] = raw["qd0"][:, j].copy()
    for j, name in enumerate(drawn_names):
        t[f"param.{name}"] = raw["drawn"][:, j].copy()
    return t


# -- progress ------------------------------------------------------------------------------------
class _Progress:
    """tqdm when installed, else one self-overwriting stderr line."""

    def __init__(self, total: int, label: str):
        self.total, self.label, self.last = total, label, -1
        try:
            from tqdm import tqdm  # type: ignore[import-untyped]

            self.bar: Any = tqdm(total=total, desc=label, unit="sample", leave=True)
        except ImportError:
            self.bar = None

    def __call__(self, done: int, total: int | None = None) -> None:
        if self.bar is not None:
            self.bar.update(done - max(self.last, 0))
        elif done != self.last:
            pct = 100.0 * done / max(self.total, 1)
            print(
                f"\r{self.label}: {done}/{self.total} samples ({pct:.0f}%)",
                end="",
                file=sys.stderr,
                flush=True,
            )
        self.last = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.last >= 0:
            print(file=sys.stderr, flush=True)


# -- running -------------------------------------------------------------------------------------
def _run_chunk(
    spec: dict[str, Any], seed: int, start: int, stop: int, threads: int | None
) -> dict[str, Any]:
    """One chunk on a Dask worker (module-level so that it pickles by reference)."""
    from gimbal_rs import _core as core

    return core.mc_study(spec, seed, start, stop, threads=threads)


def _resolve_damping(params: GimbalParams, damping: object) -> GimbalParams:
    if damping is None:
        return params
    if isinstance(damping, str):
        if damping != "unpowered":
            raise InvalidParameterError(
                f"damping = {damping!r}: expected 'unpowered', None, a number or 3 numbers"
            )
        if np.any(np.asarray(params.damping) != 0):
            return params
        return params.replace(damping=(UNPOWERED_DAMPING,) * 3)
    d = np.broadcast_to(np.asarray(damping, dtype=np.float64), (3,))
    return params.replace(damping=tuple(d))


def monte_carlo(
    params: GimbalParams,
    n: int,
    *,
    seed: int = 0,
    disturbance: DisturbanceModel | None = None,
    vary: Mapping[str, object] | None = None,
    initial: Initial | None = None,
    damping: object = "unpowered",
    t_end: float = 5.0,
    t_eval: ArrayLike | None = None,
    stats_at: str = "steps",
    trajectories: bool = False,
    rtol: float = 1e-6,
    atol: float | ArrayLike = 1e-9,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = 1_000_000,
    engine: str = "lanes",
    start: int = 0,
    threads: int | None = None,
    chunk_size: int | None = None,
    client: Any = None,
    progress: bool | Callable[[int, int], object] = False,
    label: str = "monte carlo",
) -> MonteCarloResult:
    """Run samples ``start .. start + n`` of a hand-held study in the Rust core, in parallel.

    Parameters
    ----------
    params : nominal GimbalParams of the design.
    n : number of samples.
    seed : the study's seed; sample i depends only on (seed, i).
    disturbance : the hand's motion (default :meth:`DisturbanceModel.default`).
    vary : {parameter name: distribution} (see :func:`param_index` for names), e.g.
        ``{"mc": normal(0.8, 0.05), "camera_offset[0]": uniform(-0.005, 0.005)}``.
    initial : how each sample starts (default: at rest in its equilibrium).
    damping : ``"unpowered"`` (default: :data:`UNPOWERED_DAMPING` on every joint, unless
        ``params`` has damping of its own), ``None`` (``params`` as given), or values.
    t_end : duration of each run, s.
    t_eval : (m,) output times; needed for ``trajectories`` and ``stats_at="t_eval"``.
    stats_at : ``"steps"`` (every accepted step, free) or ``"t_eval"``.
    trajectories : also return (n, m, 16) trajectories at ``t_eval``.
    rtol, atol, first_step, max_step, max_steps : integrator options, as in :func:`simulate`.
    engine : ``"lanes"`` (default): samples stepped side by side in SIMD lanes, 8 at a time,
        each with its own step size (AVX-512 or AVX2 where the CPU has them, chosen at run
        time; the same numbers on any CPU). ``"scalar"``: one sample at a time, for comparison.
        Both follow scipy's RK45 step-size control; their results agree to the tolerances
        (their sines differ in the last bit, so chaotic samples part ways over long runs).
    threads : rayon threads (default: all cores; per task on a Dask cluster, default 1).
    chunk_size : samples per core call (default: all at once locally; about 4 chunks per
        worker on Dask).
    client : a ``dask.distributed.Client``: run the chunks on its workers (same results).
    progress : True for a progress bar (tqdm if installed, else a stderr line), or a callable
        ``(done, total)``; raising KeyboardInterrupt from it stops the batch like Ctrl-C.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    MonteCarloInterrupted
        On Ctrl-C (within about 25 ms locally); ``.result`` keeps the finished samples.
    InvalidParameterError
        A bad configuration (before anything runs).
    """
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(f"params must be a GimbalParams, got {type(params).__name__}")
    if not isinstance(n, (int, np.integer)) or n < 0:
        raise InvalidParameterError(f"n = {n!r}: expected an integer >= 0")
    if not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
        raise InvalidParameterError(f"seed = {seed!r}: expected an integer in [0, 2**64)")
    if not isinstance(start, (int, np.integer)) or start < 0:
        raise InvalidParameterError(f"start = {start!r}: expected an integer >= 0")
    if stats_at not in ("steps", "t_eval"):
        raise InvalidParameterError(f"stats_at = {stats_at!r}: expected 'steps' or 't_eval'")
    if not (isinstance(t_end, (int, float)) and 0 < t_end < math.inf):
        raise InvalidParameterError(f"t_end = {t_end!r}: expected a duration > 0 (s)")
    params = _resolve_damping(params, damping)
    disturbance = DisturbanceModel.default() if disturbance is None else disturbance
    if not isinstance(disturbance, DisturbanceModel):
        raise InvalidParameterError("disturbance must be a DisturbanceModel")
    initial = Initial() if initial is None else initial
    if not isinstance(initial, Initial):
        raise InvalidParameterError(
            f"initial must be an Initial(mode=..., guess=..., q=..., qd=...), got {initial!r}"
        )
    vary = dict(vary or {})
    names = list(vary)
    varied = [
        (param_index(k), _key(f"params.{k}"), f"vary.{k}", as_distribution(v, f"vary.{k}").spec())
        for k, v in vary.items()
    ]
    te = None if t_eval is None else np.asarray(t_eval, dtype=np.float64).reshape(-1)
    comps, rec = disturbance.spec()
    spec: dict[str, Any] = {
        "params": params.to_array().tolist(),
        "vary": varied,
        "components": comps,
        "recorded": rec,
        "initial": initial.spec(),
        **_job(
            t_end, te, stats_at, trajectories, rtol, atol, first_step, max_step, max_steps, engine
        ),
    }
    meta = {
        "label": label,
        "seed": int(seed),
        "start": int(start),
        "n": int(n),
        "params": params.to_dict(),
        "vary": {k: as_distribution(v).to_dict() for k, v in vary.items()},
        "disturbance": disturbance.to_dict(),
        "initial": {
            "mode": initial.mode,
            "guess": list(initial.guess),
            "q": [d.to_dict() for d in initial.q],
            "qd": [d.to_dict() for d in initial.qd],
        },
        "t_end": float(t_end),
        "stats_at": stats_at,
        "rtol": float(rtol),
        "atol": np.atleast_1d(np.asarray(atol, dtype=np.float64)).tolist(),
        "engine": engine,
        "lane_isa": _core.lane_isa(),
        "version": _core.__version__,
    }
    # Validate everything (cheaply, on an empty range) before any work starts.
    _core.mc_study(spec, int(seed), 0, 0, threads=1)
    bar = _Progress(n, label) if progress is True else None
    cb = bar if bar is not None else (progress if callable(progress) else None)
    try:
        if client is not None:
            raw = _run_dask(client, spec, int(seed), start, n, threads, chunk_size, cb)
        else:
            raw = _run_local(spec, int(seed), start, n, threads, chunk_size, cb)
    finally:
        if bar is not None:
            bar.close()
    res = MonteCarloResult(
        table=_table(raw, names),
        meta=meta,
        trajectories=raw["trajectory"],
        trajectory_names=tuple(raw["trajectory_names"]),
        t_eval=te,
        interrupted=bool(raw["interrupted"]),
    )
    if res.interrupted:
        raise MonteCarloInterrupted(res)
    return res


def _run_local(
    spec: dict[str, Any],
    seed: int,
    start: int,
    n: int,
    threads: int | None,
    chunk_size: int | None,
    cb: Callable[[int, int], object] | None,
) -> dict[str, Any]:
    size = n if not chunk_size else max(1, int(chunk_size))
    parts: list[dict[str, Any]] = []
    done = 0
    for lo in range(start, start + max(n, 1), max(size, 1)):
        hi = min(lo + size, start + n)
        base = done

        def report(k: int, _total: int, base: int = base) -> None:
            if cb is not None:
                cb(base + k, n)

        part = _core.mc_study(spec, seed, lo, hi, threads=threads, progress=report)
        parts.append(part)
        done += hi - lo
        if part["interrupted"]:
            # Keep the finished samples; mark the chunks never started as not run.
            if hi < start + n:
                parts.append(_not_run(spec, hi, start + n))
            break
    return _merge(parts)


def _not_run(spec: dict[str, Any], lo: int, hi: int) -> dict[str, Any]:
    """The rows of samples ``lo .. hi`` that never started (a batch interrupted before them)."""
    k = hi - lo
    nt = len(spec["t_eval"] or ())
    names = list(_core.MC_TRAJECTORY_NAMES)
    return {
        "index": np.arange(lo, hi, dtype=np.int64),
        "status": np.full(k, STATUS["not_run"], dtype=np.int32),
        "message": ["not run: the batch was interrupted"] * k,
        "t_final": np.full(k, np.nan),
        "nfev": np.zeros(k, dtype=np.int64),
        "n_accepted": np.zeros(k, dtype=np.int64),
        "n_rejected": np.zeros(k, dtype=np.int64),
        "stats": np.full((k, len(_core.MC_STAT_NAMES)), np.nan),
        "stat_names": list(_core.MC_STAT_NAMES),
        "q0": np.full((k, 3), np.nan),
        "qd0": np.full((k, 3), np.nan),
        "drawn": np.full((k, len(spec.get("vary", ()))), np.nan),
        "trajectory": np.full((k, nt, len(names)), np.nan) if spec["record"] else None,
        "trajectory_names": names,
        "interrupted": True,
    }


def _run_dask(
    client: Any,
    spec: dict[str, Any],
    seed: int,
    start: int,
    n: int,
    threads: int | None,
    chunk_size: int | None,
    cb: Callable[[int, int], object] | None,
) -> dict[str, Any]:
    from distributed import as_completed

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = int(chunk_size) if chunk_size else max(1, math.ceil(n / (4 * workers)))
    bounds = [(lo, min(lo + size, start + n)) for lo in range(start, start + n, size)]
    if not bounds:
        return _core.mc_study(spec, seed, start, start, threads=1)
    futures = [
        client.submit(_run_chunk, spec, seed, lo, hi, threads or 1, pure=False) for lo, hi in bounds
    ]
    order = {f.key: k for k, f in enumerate(futures)}
    parts: list[dict[str, Any] | None] = [None] * len(bounds)
    done = 0
    try:
        for fut in as_completed(futures):
            k = order[fut.key]
            parts[k] = fut.result()
            done += bounds[k][1] - bounds[k][0]
            if cb is not None:
                cb(done, n)
    except KeyboardInterrupt:
        client.cancel(futures)
        for k, (lo, hi) in enumerate(bounds):
            if parts[k] is None:
                parts[k] = _not_run(spec, lo, hi)
    return _merge([p for p in parts if p is not None])


def run_batch(
    params: GimbalParams | Sequence[GimbalParams],
    q0: ArrayLike,
    qd0: ArrayLike | None = None,
    *,
    base: Base | None = None,
    t_end: float = 5.0,
    t_eval: ArrayLike | None = None,
    stats_at: str = "steps",
    trajectories: bool = False,
    rtol: float = 1e-6,
    atol: float | ArrayLike = 1e-9,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = 1_000_000,
    engine: str = "lanes",
    threads: int | None = None,
    progress: bool | Callable[[int, int], object] = False,
) -> MonteCarloResult:
    """Fully specified samples on all cores: initial states ``q0``, ``qd0`` (n, k), one
    parameter set for all or one per sample, one base (default fixed). The same statistics as
    :func:`monte_carlo`; parameters and damping are used as given."""
    base = FixedBase() if base is None else base
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(q0, dtype=np.float64)))
    qd = (
        np.zeros_like(q)
        if qd0 is None
        else np.ascontiguousarray(np.atleast_2d(np.asarray(qd0, dtype=np.float64)))
    )
    plist = [params] if isinstance(params, GimbalParams) else list(params)
    if not all(isinstance(p, GimbalParams) for p in plist):
        raise InvalidParameterError("params must be a GimbalParams or a sequence of them")
    rows = np.ascontiguousarray(np.stack([p.to_array() for p in plist]))
    te = None if t_eval is None else np.asarray(t_eval, dtype=np.float64).reshape(-1)
    spec = _job(
        t_end, te, stats_at, trajectories, rtol, atol, first_step, max_step, max_steps, engine
    )
    bar = _Progress(len(q), "batch") if progress is True else None
    cb = bar if bar is not None else (progress if callable(progress) else None)
    try:
        raw = _core.mc_batch(rows, base.spec(), q, qd, spec, threads=threads, progress=cb)
    finally:
        if bar is not None:
            bar.close()
    res = MonteCarloResult(
        table=_table(raw, ()),
        meta={"label": "batch", "base": base.kind},
        trajectories=raw["trajectory"],
        trajectory_names=tuple(raw["trajectory_names"]),
        t_eval=te,
        interrupted=bool(raw["interrupted"]),
    )
    if res.interrupted:
        raise MonteCarloInterrupted(res)
    return res
