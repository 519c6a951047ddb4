"""Declarative time profiles (forces, tilts, base-motion channels) evaluated in the Rust core.

Every profile knows its value and its first and second time derivatives. The Rust core evaluates
them inside the integrator with no Python call, and ``Profile.derivatives`` (and calling a profile)
asks the same Rust code (``_core.profile_eval``), so there is one implementation of each formula
and no scipy at run time.

A profile tree (sums and scalings of profiles) may be at most ``MAX_DEPTH`` (64) levels deep.

>>> from gimbal_rs import profiles
>>> p = profiles.sine(0.1, 2.0) + profiles.constant(0.5)
>>> float(p(0.0))
0.5
"""

from __future__ import annotations

import abc
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._validate import array, real, short
from .errors import InvalidParameterError

__all__ = [
    "MAX_DEPTH",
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


#: Deepest nesting of sums and scalings (the root is level 1), the same limit as the core's.
MAX_DEPTH: int = _core.PROFILE_MAX_DEPTH


def _num(owner: str, name: str, v: object) -> float:
    """``v`` as a finite float, or an InvalidParameterError naming ``owner`` and ``name``."""
    return real(f"{owner}: {name}", v)


def _floats(owner: str, name: str, v: object) -> tuple[float, ...]:
    """A 1-D sequence of finite floats (one number: a sequence of one), or an
    InvalidParameterError."""
    a = array(f"{owner}: {name}", v, expected="a sequence of finite real numbers", finite=True)
    if a.ndim > 1:
        raise InvalidParameterError(f"{owner}: {name} must be 1-D, got shape {a.shape}")
    return tuple(a.reshape(-1).tolist())


class Profile(abc.ABC):
    """A scalar function of time with exact first and second derivatives (abstract: build
    profiles with the constructors below)."""

    if TYPE_CHECKING:  # read-only to users: leaves set it per class, Sum and Scaled compute it

        @property
        def discontinuous(self) -> bool: ...

    else:
        #: True when the profile has jumps in its value (a hard step or pulse): allowed for
        #: forces and torques, refused for base motion, whose acceleration must exist.
        discontinuous = False
    #: numpy defers arithmetic with arrays to the profile (``array * p`` is refused with a
    #: message, not turned into an array of profiles).
    __array_ufunc__ = None

    @abc.abstractmethod
    def spec(self) -> Spec:
        """The (kind, numbers, children) form the Rust core takes."""

    @property
    def depth(self) -> int:
        """Levels of the profile tree (1 for a leaf)."""
        return 1

    def derivatives(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Value, first and second derivative at ``t`` (scalar or array of any shape), evaluated
        by the Rust core. Times must be finite; a value that overflows raises
        InvalidParameterError."""
        tt = array("profile times t", t, expected="a time or an array of times (s)")
        out = _core.profile_eval(self.spec(), tt.reshape(-1))
        return out[0].reshape(tt.shape), out[1].reshape(tt.shape), out[2].reshape(tt.shape)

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
        return Scaled(_num("Profile * k", "k", k), self)

    __rmul__ = __mul__


@dataclass(frozen=True)
class Constant(Profile):
    value: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _num("constant", "value", self.value))

    def spec(self) -> Spec:
        return ("constant", [self.value], [])


@dataclass(frozen=True)
class Sine(Profile):
    """``offset + amplitude * sin(2 pi frequency t + phase)``; frequency in Hz."""

    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for f in ("amplitude", "frequency", "phase", "offset"):
            object.__setattr__(self, f, _num("sine", f, getattr(self, f)))

    def spec(self) -> Spec:
        return ("sine", [self.amplitude, self.frequency, self.phase, self.offset], [])


@dataclass(frozen=True)
class SumOfSines(Profile):
    """``offset + sum_k a_k sin(2 pi f_k t + phi_k)``."""

    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    phases: tuple[float, ...] | None = None
    offset: float = 0.0

    if TYPE_CHECKING:  # what the constructor takes; __post_init__ makes the fields' tuples

        def __init__(
            self,
            amplitudes: ArrayLike,
            frequencies: ArrayLike,
            phases: ArrayLike | None = None,
            offset: float = 0.0,
        ) -> None: ...

    def __post_init__(self) -> None:
        a = _floats("sum_of_sines", "amplitudes", self.amplitudes)
        f = _floats("sum_of_sines", "frequencies", self.frequencies)
        p = (0.0,) * len(a) if self.phases is None else _floats("sum_of_sines", "phases",
                                                                self.phases)  # fmt: skip
        if not (len(a) == len(f) == len(p)):
            raise InvalidParameterError(
                f"sum_of_sines: amplitudes ({len(a)}), frequencies ({len(f)}) and phases "
                f"({len(p)}) must have the same length"
            )
        object.__setattr__(self, "offset", _num("sum_of_sines", "offset", self.offset))
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "frequencies", f)
        object.__setattr__(self, "phases", p)

    def spec(self) -> Spec:
        nums = [float(self.offset)]
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases or (), strict=True):
            nums += [a, f, p]
        return ("sum_of_sines", nums, [])


@dataclass(frozen=True)
class SmoothStep(Profile):
    """From ``v0`` (before ``t0``) to ``v1`` (after ``t1``) along the quintic smoothstep
    ``10 s^3 - 15 s^4 + 6 s^5``: continuous value, velocity and acceleration (C2)."""

    t0: float
    t1: float
    v0: float = 0.0
    v1: float = 1.0

    def __post_init__(self) -> None:
        for f in ("t0", "t1", "v0", "v1"):
            object.__setattr__(self, f, _num("smooth_step", f, getattr(self, f)))
        if not self.t1 > self.t0:
            raise InvalidParameterError(
                f"smooth_step: t1 = {self.t1!r} must be greater than t0 = {self.t0!r}"
            )

    def spec(self) -> Spec:
        return ("smooth_step", [self.t0, self.t1, self.v0, self.v1], [])


@dataclass(frozen=True)
class Step(Profile):
    """A hard step to ``v1`` at ``t0``, from ``v0`` (keyword only) before it: see :func:`step`."""

    t0: float
    v1: float = 1.0
    v0: float = field(default=0.0, kw_only=True)
    discontinuous = True

    def __post_init__(self) -> None:
        for f in ("t0", "v1", "v0"):
            object.__setattr__(self, f, _num("step", f, getattr(self, f)))

    def spec(self) -> Spec:
        return ("step", [self.t0, self.v0, self.v1], [])


@dataclass(frozen=True)
class Pulse(Profile):
    """A rectangular pulse of height ``amplitude`` on ``[t0, t0 + width)``, zero elsewhere."""

    t0: float
    width: float
    amplitude: float = 1.0
    discontinuous = True

    def __post_init__(self) -> None:
        for f in ("t0", "width", "amplitude"):
            object.__setattr__(self, f, _num("pulse", f, getattr(self, f)))
        if not self.width > 0:
            raise InvalidParameterError(f"pulse: width = {self.width!r} must be > 0")

    def spec(self) -> Spec:
        return ("pulse", [self.t0, self.width, self.amplitude], [])


@dataclass(frozen=True)
class Polynomial(Profile):
    """``c0 + c1 t + c2 t^2 + ...``: ramps and constant accelerations."""

    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        c = _floats("polynomial", "coefficients", self.coefficients)
        if not c:
            raise InvalidParameterError("polynomial: give at least one coefficient (c0, c1, ...)")
        object.__setattr__(self, "coefficients", c)

    def spec(self) -> Spec:
        return ("polynomial", list(self.coefficients), [])


@dataclass(frozen=True, eq=False)
class Spline(Profile):
    """A C2 natural cubic spline through the table ``(t, values)``.

    Outside the table it continues along the end tangents (the natural spline's second derivative
    is zero at the ends, so the continuation stays C2).
    """

    t: FloatArray
    values: FloatArray

    if TYPE_CHECKING:  # what the constructor takes; __post_init__ makes the fields' arrays

        def __init__(self, t: ArrayLike, values: ArrayLike) -> None: ...

    def __post_init__(self) -> None:
        t = array("spline: t", self.t, expected="a 1-D array of real numbers", copy=True)
        y = array("spline: values", self.values, expected="a 1-D array of real numbers",
                  copy=True)  # fmt: skip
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
                f"spline: t must be strictly increasing, but t[{i}] = {t[i]!r} and "
                f"t[{i + 1}] = {t[i + 1]!r}; sort the table (and drop duplicate times)"
            )
        t.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", y)

    def spec(self) -> Spec:
        return ("spline", [float(len(self.t)), *self.t.tolist(), *self.values.tolist()], [])

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Spline) and np.array_equal(self.t, other.t)
                and np.array_equal(self.values, other.values))  # fmt: skip

    __hash__ = None  # type: ignore[assignment]


def _check_depth(owner: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise InvalidParameterError(
            f"{owner}: the profile tree would be {depth} levels deep, more than MAX_DEPTH = "
            f"{MAX_DEPTH}; nest sums and scalings less deeply (add terms into one sum instead)"
        )


@dataclass(frozen=True)
class Sum(Profile):
    terms: tuple[Profile, ...] = field(default_factory=tuple)
    if TYPE_CHECKING:  # an attribute __post_init__ sets (not a field at run time)
        _depth: int = field(init=False)

    def __post_init__(self) -> None:
        flat: list[Profile] = []
        for p in self.terms:
            if not isinstance(p, Profile):
                raise InvalidParameterError(
                    f"Sum: {short(p)} is not a Profile; build terms with gimbal_rs.profiles"
                )
            flat.extend(p.terms if isinstance(p, Sum) else (p,))
        depth = 1 + max((p.depth for p in flat), default=0)
        _check_depth("Sum", depth)
        object.__setattr__(self, "terms", tuple(flat))
        object.__setattr__(self, "_depth", depth)

    @property
    def depth(self) -> int:
        return self._depth

    @property
    def discontinuous(self) -> bool:
        return any(p.discontinuous for p in self.terms)

    def spec(self) -> Spec:
        return ("sum", [], [p.spec() for p in self.terms])


@dataclass(frozen=True)
class Scaled(Profile):
    factor: float
    inner: Profile
    if TYPE_CHECKING:  # an attribute __post_init__ sets (not a field at run time)
        _depth: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "factor", _num("Scaled", "factor", self.factor))
        if not isinstance(self.inner, Profile):
            raise InvalidParameterError(
                f"Scaled: {short(self.inner)} is not a Profile; build it with gimbal_rs.profiles"
            )
        _check_depth("Scaled", 1 + self.inner.depth)
        object.__setattr__(self, "_depth", 1 + self.inner.depth)

    @property
    def depth(self) -> int:
        return self._depth

    @property
    def discontinuous(self) -> bool:
        return self.inner.discontinuous

    def spec(self) -> Spec:
        return ("scale", [self.factor], [self.inner.spec()])


# -- constructors (the documented public spelling) ---------------------------------------------
def constant(value: float) -> Constant:
    """A constant ``value``."""
    return Constant(value)


def sine(amplitude: float, frequency: float, phase: float = 0.0, offset: float = 0.0) -> Sine:
    """``offset + amplitude * sin(2 pi frequency t + phase)``, frequency in Hz."""
    return Sine(amplitude, frequency, phase, offset)


def sum_of_sines(
    amplitudes: Sequence[float],
    frequencies: Sequence[float],
    phases: Sequence[float] | None = None,
    offset: float = 0.0,
) -> SumOfSines:
    """``offset + sum_k amplitudes[k] sin(2 pi frequencies[k] t + phases[k])``."""
    return SumOfSines(amplitudes, frequencies, phases, offset)


def smooth_step(t0: float, t1: float, v0: float = 0.0, v1: float = 1.0) -> SmoothStep:
    """A C2 (quintic) transition from ``v0`` at ``t0`` to ``v1`` at ``t1``."""
    return SmoothStep(t0, t1, v0, v1)


def step(t0: float, v1: float = 1.0, *values: float, v0: float = 0.0) -> Step:
    """A hard step to ``v1`` at ``t0``: ``step(t0, v1)``, from ``v0 = 0`` unless given by keyword
    (``step(t0, v1, v0=...)``). Only ``t0`` and ``v1`` are positional: :func:`smooth_step` orders
    its values ``(v0, v1)``, so a third positional value would read either way and is refused.

    Its value jumps at ``t0`` (its derivatives are 0 on either side, none at the jump): use it
    for a force, a torque, or a controller's reference or pointing direction (a set-point
    change; the law sees no derivative kick), not for base motion, whose acceleration must
    exist (there: :func:`smooth_step`). The integrator restarts at the jump."""
    if values:
        raise InvalidParameterError(
            f"step({t0!r}, {v1!r}, {', '.join(repr(v) for v in values)}): give the value before "
            "the step by keyword, step(t0, v1, v0=...) (only t0 and v1, the value after the "
            "step, are positional; smooth_step(t0, t1, v0, v1) orders its values the other way)"
        )
    return Step(t0, v1, v0=v0)


def pulse(t0: float, width: float, amplitude: float = 1.0) -> Pulse:
    """A rectangular pulse of height ``amplitude`` from ``t0`` to ``t0 + width``."""
    return Pulse(t0, width, amplitude)


def polynomial(*coefficients: float) -> Polynomial:
    """``c0 + c1 t + c2 t^2 + ...``; ``polynomial(0, 0, a / 2)`` is a constant acceleration a."""
    return Polynomial(coefficients)


def spline(t: ArrayLike, values: ArrayLike) -> Spline:
    """A C2 natural cubic spline through a sampled table (e.g. a recorded motion channel)."""
    return Spline(t, values)


def from_function(fn: Callable[[FloatArray], ArrayLike], t: ArrayLike) -> Spline:
    """The slow path for an arbitrary Python function of time: it is sampled once on the grid
    ``t`` and played through a C2 spline, so no Python call sits in the integrator's loop.
    Choose the grid fine enough for the function's fastest variation."""
    if not callable(fn):
        raise InvalidParameterError(f"from_function: fn = {short(fn)} is not callable")
    # The grid is checked before fn sees it (the spline's checks, on the times alone).
    try:
        tt = Spline(t, t).t
    except InvalidParameterError as e:
        raise InvalidParameterError(f"from_function: the grid t: {e}") from None
    raw = fn(tt.copy())
    values = array("from_function: fn(t)", raw, expected="real numbers, one per time")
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
    if isinstance(value, numbers.Number) or (isinstance(value, np.ndarray) and value.ndim == 0):
        # A number (refused by the one rule if it is a bool or complex), or a 0-d array of one.
        return Constant(_num(name, "value", value))
    if callable(value):
        raise InvalidParameterError(
            f"{name}: a Python function is not a profile; sample it onto a grid with "
            "gimbal_rs.profiles.from_function(fn, t) (played through a C2 spline)"
        )
    raise InvalidParameterError(
        f"{name}: expected a number or a gimbal_rs.profiles profile, got {short(value)}"
    )
