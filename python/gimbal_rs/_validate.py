"""The one check of a real-number argument, for every constructor and function of the package:
what counts as a real number (a Python or numpy int or float, or anything ``float()`` takes
that is not a bool, str or bytes; an int beyond double range is +-inf) and how a refusal reads
(``WHAT = VALUE: expected a real number``, ``... must be finite``, ``... must be >= LO``)."""

from __future__ import annotations

import math

from .errors import InvalidParameterError


def short(v: object, n: int = 80) -> str:
    """``repr(v)``, cut to ``n`` characters."""
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def real(
    what: str, v: object, *, finite: bool = True, lo: float | None = None, strict: bool = False
) -> float:
    """``v`` as a float, or an InvalidParameterError naming ``what`` (``"Motor: viscous"``).

    NaN is refused always, +-inf unless ``finite=False``; with ``lo`` the value must be at least
    ``lo`` (above it when ``strict``)."""
    if type(v) is float:  # the common case, without the checks below
        f = v
    elif isinstance(v, (bool, str, bytes)):
        raise InvalidParameterError(f"{what} = {short(v)}: expected a real number")
    else:
        try:
            f = float(v)  # type: ignore[arg-type]
        except OverflowError:  # an int (or a fraction) beyond double range
            f = math.inf if v > 0 else -math.inf  # type: ignore[operator]
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{what} = {short(v)}: expected a real number") from None
    if math.isnan(f):
        raise InvalidParameterError(f"{what} = {short(v)} must be a number, not NaN")
    if finite and math.isinf(f):
        raise InvalidParameterError(f"{what} = {short(v)} must be finite")
    if lo is not None and (f < lo or (strict and f == lo)):
        raise InvalidParameterError(f"{what} = {short(v)} must be {'>' if strict else '>='} {lo}")
    return f
