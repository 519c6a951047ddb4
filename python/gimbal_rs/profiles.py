"""Declarative time profiles (forces, tilts, base-motion channels) evaluated in the Rust core.

Every profile knows its value and its first and second time derivatives. The Rust core evaluates
them inside the integrator with no Python call; ``Profile.derivatives`` evaluates the same
formulas in numpy (used by plots and by the independent sympy reference).

>>> from gimbal_rs import profiles
>>> p = profiles.sine(0.1, 2.0) + profiles.constant(0.5)
>>> float(p(0.0))
0.5
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InvalidParameterError

__all__ = [
    "Profile",
    "Constant",
    "Sine",
    "SumOfSines",
    "SmoothStep",
    "Step",
    "Pulse",
    "Polynomial",
    "Spline",
    "Sum",
    "Scaled",
    "constant",
    "sine",
    "sum_of_sines",
    "smooth_step",
    "step",
    "pulse",
    "polynomial",
    "spline",
    "from_function",
    "as_profile",
]

Spec = tuple[str, list[float], list["Spec"]]
FloatArray = NDArray[np.float64]


def _finite(owner: str, **values: float) -> None:
    for name, v in values.items():
        if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            raise InvalidParameterError(f"{owner}: {name} = {v!r} must be a finite real number")


class Profile(abc.ABC):
    """A scalar function of time with exact first and second derivatives (abstract: build
    profiles with the constructors below)."""

    #: True when the profile has jumps in its value (a hard step or pulse): allowed for forces and
    #: torques, refused for base motion, whose acceleration must exist.
    discontinuous: bool = False

    @abc.abstractmethod
    def spec(self) -> Spec:
        """The (kind, numbers, children) form the Rust core takes."""

    @abc.abstractmethod
    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Value, first and second derivative at ``t`` (scalar or array), in numpy."""

    def __call__(self, t: ArrayLike) -> FloatArray:
        return self.derivatives(t)[0]

    def __add__(self, other: Profile | float) -> Profile:
        return Sum((self, as_profile(other)))

    __radd__ = __add__

    def __sub__(self, other: Profile | float) -> Profile:
        return Sum((self, Scaled(-1.0, as_profile(other))))

    def __neg__(self) -> Profile:
        return Scaled(-1.0, self)

    def __mul__(self, k: float) -> Profile:
        _finite("Profile * k", k=k)
        return Scaled(float(k), self)

    __rmul__ = __mul__


def _t(t: ArrayLike) -> FloatArray:
    return np.asarray(t, dtype=np.float64)


@dataclass(frozen=True)
class Constant(Profile):
    value: float = 0.0

    def __post_init__(self) -> None:
        _finite("constant", value=self.value)

    def spec(self) -> Spec:
        return ("constant", [float(self.value)], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.zeros_like(_t(t))
        return z + self.value, z, z.copy()


@dataclass(frozen=True)
class Sine(Profile):
    """``offset + amplitude * sin(2 pi frequency t + phase)``; frequency in Hz."""

    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        _finite("sine", amplitude=self.amplitude, frequency=self.frequency, phase=self.phase,
                offset=self.offset)  # fmt: skip

    def spec(self) -> Spec:
        return ("sine", [self.amplitude, self.frequency, self.phase, self.offset], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        w = 2.0 * math.pi * self.frequency
        arg = w * _t(t) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitude
        return self.offset + a * s, a * w * c, -a * w * w * s


@dataclass(frozen=True)
class SumOfSines(Profile):
    """``offset + sum_k a_k sin(2 pi f_k t + phi_k)``."""

    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    phases: tuple[float, ...] | None = None
    offset: float = 0.0

    def __post_init__(self) -> None:
        a = tuple(float(x) for x in np.atleast_1d(self.amplitudes))
        f = tuple(float(x) for x in np.atleast_1d(self.frequencies))
        p = (0.0,) * len(a) if self.phases is None else tuple(
            float(x) for x in np.atleast_1d(self.phases))  # fmt: skip
        if not (len(a) == len(f) == len(p)):
            raise InvalidParameterError(
                f"sum_of_sines: amplitudes ({len(a)}), frequencies ({len(f)}) and phases "
                f"({len(p)}) must have the same length"
            )
        if not all(map(math.isfinite, a + f + p)) or not math.isfinite(self.offset):
            raise InvalidParameterError("sum_of_sines: every amplitude, frequency, phase and the "
                                        "offset must be finite")  # fmt: skip
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "frequencies", f)
        object.__setattr__(self, "phases", p)

    def spec(self) -> Spec:
        nums = [float(self.offset)]
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases or (), strict=True):
            nums += [a, f, p]
        return ("sum_of_sines", nums, [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        v = np.zeros_like(tt) + self.offset
        d1 = np.zeros_like(tt)
        d2 = np.zeros_like(tt)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases or (), strict=True):
            w = 2.0 * math.pi * f
            s, c = np.sin(w * tt + p), np.cos(w * tt + p)
            v = v + a * s
            d1 = d1 + a * w * c
            d2 = d2 - a * w * w * s
        return v, d1, d2


@dataclass(frozen=True)
class SmoothStep(Profile):
    """From ``v0`` (before ``t0``) to ``v1`` (after ``t1``) along the quintic smoothstep
    ``10 s^3 - 15 s^4 + 6 s^5``: continuous value, velocity and acceleration (C2)."""

    t0: float
    t1: float
    v0: float = 0.0
    v1: float = 1.0

    def __post_init__(self) -> None:
        _finite("smooth_step", t0=self.t0, t1=self.t1, v0=self.v0, v1=self.v1)
        if not self.t1 > self.t0:
            raise InvalidParameterError(
                f"smooth_step: t1 = {self.t1} must be greater than t0 = {self.t0}"
            )

    def spec(self) -> Spec:
        return ("smooth_step", [self.t0, self.t1, self.v0, self.v1], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        dur = self.t1 - self.t0
        s = np.clip((tt - self.t0) / dur, 0.0, 1.0)
        inside = (tt > self.t0) & (tt < self.t1)
        dv = self.v1 - self.v0
        h = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        h1 = np.where(inside, 30.0 * s * s * (1.0 - s) ** 2, 0.0)
        h2 = np.where(inside, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s), 0.0)
        return self.v0 + dv * h, dv * h1 / dur, dv * h2 / dur**2


@dataclass(frozen=True)
class Step(Profile):
    """A hard step from ``v0`` to ``v1`` at ``t0`` (forces and torques only)."""

    t0: float
    v1: float = 1.0
    v0: float = 0.0
    discontinuous = True

    def __post_init__(self) -> None:
        _finite("step", t0=self.t0, v0=self.v0, v1=self.v1)

    def spec(self) -> Spec:
        return ("step", [self.t0, self.v0, self.v1], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        z = np.zeros_like(tt)
        return np.where(tt >= self.t0, self.v1, self.v0) + z, z, z.copy()


@dataclass(frozen=True)
class Pulse(Profile):
    """A rectangular pulse of height ``amplitude`` on ``[t0, t0 + width)``, zero elsewhere."""

    t0: float
    width: float
    amplitude: float = 1.0
    discontinuous = True

    def __post_init__(self) -> None:
        _finite("pulse", t0=self.t0, width=self.width, amplitude=self.amplitude)
        if not self.width > 0:
            raise InvalidParameterError(f"pulse: width = {self.width} must be > 0")

    def spec(self) -> Spec:
        return ("pulse", [self.t0, self.width, self.amplitude], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        z = np.zeros_like(tt)
        on = (tt >= self.t0) & (tt < self.t0 + self.width)
        return np.where(on, self.amplitude, 0.0) + z, z, z.copy()


@dataclass(frozen=True)
class Polynomial(Profile):
    """``c0 + c1 t + c2 t^2 + ...``: ramps and constant accelerations."""

    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        c = tuple(float(x) for x in np.atleast_1d(self.coefficients))
        if not c:
            raise InvalidParameterError("polynomial: give at least one coefficient (c0, c1, ...)")
        if not all(map(math.isfinite, c)):
            raise InvalidParameterError(f"polynomial: coefficients {c} must be finite")
        object.__setattr__(self, "coefficients", c)

    def spec(self) -> Spec:
        return ("polynomial", list(self.coefficients), [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        c = np.polynomial.Polynomial(self.coefficients)
        return c(tt) + 0.0 * tt, c.deriv(1)(tt) + 0.0 * tt, c.deriv(2)(tt) + 0.0 * tt


@dataclass(frozen=True, eq=False)
class Spline(Profile):
    """A C2 natural cubic spline through the table ``(t, values)``.

    Outside the table it continues along the end tangents (the natural spline's second derivative
    is zero at the ends, so the continuation stays C2).
    """

    t: FloatArray
    values: FloatArray

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        y = np.array(self.values, dtype=np.float64)
        if t.ndim != 1 or y.ndim != 1 or t.shape != y.shape:
            raise InvalidParameterError(
                f"spline: t and values must be 1-D arrays of the same length, got shapes "
                f"{t.shape} and {y.shape}"
            )
        if t.size < 2:
            raise InvalidParameterError("spline: the table needs at least 2 points")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise InvalidParameterError("spline: the table holds NaN or infinite values")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            i = int(bad[0])
            raise InvalidParameterError(
                f"spline: t must be strictly increasing, but t[{i}] = {t[i]} and "
                f"t[{i + 1}] = {t[i + 1]}; sort the table (and drop duplicate times)"
            )
        t.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", y)

    def spec(self) -> Spec:
        return ("spline", [float(len(self.t)), *self.t.tolist(), *self.values.tolist()], [])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        from scipy.interpolate import CubicSpline

        cs = CubicSpline(self.t, self.values, bc_type="natural", extrapolate=True)
        tt = _t(t)
        lo, hi = self.t[0], self.t[-1]
        tc = np.clip(tt, lo, hi)
        v, d1, d2 = cs(tc), cs(tc, 1), cs(tc, 2)
        # Linear continuation beyond the table.
        v = v + d1 * (tt - tc)
        d2 = np.where((tt < lo) | (tt > hi), 0.0, d2)
        return np.asarray(v), np.asarray(d1), np.asarray(d2)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Spline) and np.array_equal(self.t, other.t)
                and np.array_equal(self.values, other.values))  # fmt: skip

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Sum(Profile):
    terms: tuple[Profile, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        flat: list[Profile] = []
        for p in self.terms:
            if not isinstance(p, Profile):
                raise InvalidParameterError(f"Sum: {p!r} is not a Profile")
            flat.extend(p.terms if isinstance(p, Sum) else (p,))
        object.__setattr__(self, "terms", tuple(flat))

    @property
    def discontinuous(self) -> bool:  # type: ignore[override]
        return any(p.discontinuous for p in self.terms)

    def spec(self) -> Spec:
        return ("sum", [], [p.spec() for p in self.terms])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        tt = _t(t)
        acc = [np.zeros_like(tt), np.zeros_like(tt), np.zeros_like(tt)]
        for p in self.terms:
            for k, d in enumerate(p.derivatives(tt)):
                acc[k] = acc[k] + d
        return acc[0], acc[1], acc[2]


@dataclass(frozen=True)
class Scaled(Profile):
    factor: float
    inner: Profile

    @property
    def discontinuous(self) -> bool:  # type: ignore[override]
        return self.inner.discontinuous

    def spec(self) -> Spec:
        return ("scale", [self.factor], [self.inner.spec()])

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        v, d1, d2 = self.inner.derivatives(t)
        return self.factor * v, self.factor * d1, self.factor * d2


# -- constructors (the documented public spelling) ---------------------------------------------
def constant(value: float) -> Constant:
    """A constant ``value``."""
    return Constant(float(value))


def sine(amplitude: float, frequency: float, phase: float = 0.0, offset: float = 0.0) -> Sine:
    """``offset + amplitude * sin(2 pi frequency t + phase)``, frequency in Hz."""
    return Sine(float(amplitude), float(frequency), float(phase), float(offset))


def sum_of_sines(
    amplitudes: Sequence[float],
    frequencies: Sequence[float],
    phases: Sequence[float] | None = None,
    offset: float = 0.0,
) -> SumOfSines:
    """``offset + sum_k amplitudes[k] sin(2 pi frequencies[k] t + phases[k])``."""
    return SumOfSines(tuple(amplitudes), tuple(frequencies),
                      None if phases is None else tuple(phases), float(offset))  # fmt: skip


def smooth_step(t0: float, t1: float, v0: float = 0.0, v1: float = 1.0) -> SmoothStep:
    """A C2 (quintic) transition from ``v0`` at ``t0`` to ``v1`` at ``t1``."""
    return SmoothStep(float(t0), float(t1), float(v0), float(v1))


def step(t0: float, v1: float = 1.0, v0: float = 0.0) -> Step:
    """A hard step from ``v0`` to ``v1`` at ``t0`` (forces and torques only)."""
    return Step(float(t0), float(v1), float(v0))


def pulse(t0: float, width: float, amplitude: float = 1.0) -> Pulse:
    """A rectangular pulse of height ``amplitude`` from ``t0`` to ``t0 + width``."""
    return Pulse(float(t0), float(width), float(amplitude))


def polynomial(*coefficients: float) -> Polynomial:
    """``c0 + c1 t + c2 t^2 + ...``; ``polynomial(0, 0, a / 2)`` is a constant acceleration a."""
    return Polynomial(tuple(float(c) for c in coefficients))


def spline(t: ArrayLike, values: ArrayLike) -> Spline:
    """A C2 natural cubic spline through a sampled table (e.g. a recorded motion channel)."""
    return Spline(np.asarray(t, dtype=np.float64), np.asarray(values, dtype=np.float64))


def from_function(fn: Callable[[FloatArray], ArrayLike], t: ArrayLike) -> Spline:
    """The slow path for an arbitrary Python function of time: it is sampled once on the grid
    ``t`` and played through a C2 spline, so no Python call sits in the integrator's loop.
    Choose the grid fine enough for the function's fastest variation."""
    tt = np.asarray(t, dtype=np.float64)
    values = np.asarray(fn(tt), dtype=np.float64)
    if values.size != tt.size:
        raise InvalidParameterError(
            f"from_function: fn(t) gave {values.size} values for {tt.size} times; it must map "
            "an array of times to an array of values of the same length"
        )
    return spline(tt, values.reshape(tt.shape))


def as_profile(value: Profile | float | int, name: str = "profile") -> Profile:
    """A profile from a profile or a plain number (a constant)."""
    if isinstance(value, Profile):
        return value
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return constant(float(value))
    raise InvalidParameterError(
        f"{name}: expected a number or a gimbal_rs.profiles profile, got {value!r}"
    )
