"""The laws of the scalars a study draws: fixed, uniform, normal, truncated normal, lognormal,
triangular and choice, checked by the core's own rules."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._validate import array, real, short
from ..errors import InvalidParameterError


@dataclass(frozen=True)
class Distribution:
    """The law of one scalar. Build with :func:`normal`, :func:`uniform`, :func:`truncnormal`,
    :func:`lognormal`, :func:`triangular`, :func:`choice` or :func:`fixed`, or by hand:
    ``Distribution("normal", (mean, sd))`` (the numbers in the order of ``to_dict``; lognormal:
    ``(mu, sigma)`` of the underlying normal). Either way the law is checked where it is made,
    by the same rules (:func:`gimbal_rs._validate.real` for each number's type, then the core's
    ``mc_check_dist``), so a bad one is refused there with an InvalidParameterError, never when
    a study runs."""

    kind: str
    args: tuple[float, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str):
            raise InvalidParameterError(
                f"Distribution: kind = {short(self.kind)}: expected the name of a law, one of "
                f"{', '.join([*_DIST_ARGS, 'choice'])}"
            )
        raw = self.args
        if isinstance(raw, (str, bytes)) or not isinstance(raw, Iterable):
            raise InvalidParameterError(
                f"Distribution: args = {short(raw)}: expected a tuple of numbers (the "
                f"{self.kind} law's parameters)"
            )
        vals = list(raw)
        names = _DIST_ARGS.get(self.kind)
        if names is None or len(names) != len(vals):  # (the core names the arity's fault)
            names = tuple(f"{'values' if self.kind == 'choice' else 'args'}[{i}]"
                          for i in range(len(vals)))  # fmt: skip
        nums = _args(self.kind, **dict(zip(names, vals, strict=True)))
        object.__setattr__(self, "args", nums)
        # The core's own rules (the kinds, arity, ranges, finiteness: a NaN standing for a
        # missing number is refused here too); `what` only words the refusal.
        known = self.kind in _DIST_ARGS or self.kind == "choice"
        _core.mc_check_dist("distribution" if known else "kind of", self.kind, list(nums))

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


def _args(kind: str, **values: object) -> tuple[float, ...]:
    """The numbers of a distribution as floats, each under the one rule for numbers (an int
    beyond double range is +-inf; their ranges, and a NaN standing for a missing number, are
    checked by the core)."""
    return tuple(
        v if isinstance(v, float) and math.isnan(v) else real(f"{kind}: {name}", v, finite=False)
        for name, v in values.items()
    )


def fixed(value: float) -> Distribution:
    return Distribution("fixed", (value,))


def uniform(low: float, high: float) -> Distribution:
    return Distribution("uniform", (low, high))


def normal(mean: float, sd: float) -> Distribution:
    return Distribution("normal", (mean, sd))


def truncnormal(
    mean: float, sd: float, low: float = -math.inf, high: float = math.inf
) -> Distribution:
    """Normal(mean, sd) restricted to [low, high]: needs a finite mean, a finite sd > 0 and
    low < high (either may be infinite); the window may lie anywhere, however far in a tail."""
    return Distribution("truncnormal", (mean, sd, low, high))


def lognormal(median: float, sigma: float) -> Distribution:
    """exp(N(log(median), sigma)): positive, with the given median."""
    med = real("lognormal: median", median, finite=False)
    if not 0 < med < math.inf:
        raise InvalidParameterError(f"lognormal: median = {median!r} must be finite and > 0")
    return Distribution("lognormal", (math.log(med), sigma))


def triangular(low: float, mode: float, high: float) -> Distribution:
    return Distribution("triangular", (low, mode, high))


def choice(values: Sequence[float]) -> Distribution:
    """One of ``values``, each equally likely."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise InvalidParameterError(
            f"choice: values = {short(values)}: expected a sequence of numbers"
        )
    if hasattr(values, "__array__"):  # an array, a pandas Series: numbers under the one rule
        a = array("choice: values", values, expected="a sequence of numbers")
        if a.ndim != 1:
            raise InvalidParameterError(
                f"choice: values = {short(values)}: expected a sequence of numbers, not an "
                f"array of shape {a.shape}"
            )
        values = a.tolist()
    return Distribution("choice", tuple(values))


def as_distribution(value: object, name: str = "value") -> Distribution:
    """A distribution from a number (fixed), a :class:`Distribution`, or a config table such as
    ``{dist = "normal", mean = 0.8, sd = 0.05}`` / ``{dist = "choice", values = [...]}``."""
    if isinstance(value, Distribution):
        return value
    if isinstance(value, numbers.Number) or (isinstance(value, np.ndarray) and value.ndim == 0):
        return _named(fixed, name, value)  # a number too large for a double is refused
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
            extra = set(value) - {"dist", "median", "sigma"}
            if extra or "sigma" not in value:
                raise InvalidParameterError(
                    f"{name}: a lognormal distribution by its median takes median, sigma; "
                    + (f"unknown {sorted(extra)}" if extra else "missing ['sigma']")
                )
            return _named(lognormal, name, value["median"], value["sigma"])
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
        args = tuple(value.get(n, optional.get(n, math.nan)) for n in names)
        return _named(Distribution, name, kind, args)
    raise InvalidParameterError(
        f"{name}: expected a number or a distribution table (e.g. {{dist = 'normal', mean = 0.8, "
        f"sd = 0.05}}), got {value!r}"
    )


def _named(fn: Callable[..., Distribution], name: str, *args: Any) -> Distribution:
    try:
        return fn(*args)
    except InvalidParameterError as e:
        raise InvalidParameterError(f"{name}: {e}") from None
    except (TypeError, ValueError, OverflowError) as e:
        raise InvalidParameterError(f"{name}: {e}") from None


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
