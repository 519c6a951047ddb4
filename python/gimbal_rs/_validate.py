"""The one check of a number, a count and an array argument, for every constructor and function
of the package.

* :func:`real`: what counts as a real number (a Python or numpy int or float, a 0-d array of one,
  or anything ``float()`` takes that is not a bool, str, bytes, complex number or date; an int
  beyond double range is +-inf) and how a refusal reads (``WHAT = VALUE: expected a real
  number``, ``... must be finite``, ``... must be >= LO``).
* :func:`count`: an integer count, index or seed (a Python or numpy integer, an integral float,
  a 0-d array of one; not a bool), within its range.
* :func:`array`: what a NumPy user passes as an array - any strides, order, writeability, any
  integer or floating dtype, a 0-d array, a pandas Series or Index, (nested) lists and tuples of
  numbers or numpy scalars - as a C-contiguous float64 array; strings, bytes, bools, complex
  numbers, dates, None, objects that are not numbers and ragged nested lists are refused, the
  argument and the expected shape named.
"""

from __future__ import annotations

import datetime
import inspect
import math
from collections.abc import Sequence
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidParameterError

FloatArray = NDArray[np.float64]

#: What an array of each refused numpy dtype kind holds, for the refusal's wording.
_KINDS = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "strings",
    "S": "bytes",
    "M": "dates (datetime64)",
    "m": "time spans (timedelta64)",
    "V": "structured records",
}

_DATES = (datetime.date, datetime.time, datetime.timedelta, np.datetime64, np.timedelta64)


def short(v: object, n: int = 80) -> str:
    """``repr(v)``, cut to ``n`` characters."""
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def _not_number(v: object) -> str | None:
    """Why the scalar ``v`` is not a real number although ``float()`` may take it (None: no
    such reason)."""
    if v is None:
        return "None"
    if isinstance(v, (bool, np.bool_)):
        return "a bool"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, (bytes, bytearray)):
        return "bytes"
    if isinstance(v, (complex, np.complexfloating)):
        return "a complex number"
    if isinstance(v, _DATES):
        return "a date or time"
    return None


def _unwrap(what: str, v: object, expected: str) -> object:
    """The element of a 0-d array (or array-like); an array of any other shape is refused."""
    if isinstance(v, np.generic) or not hasattr(v, "__array__"):
        return v
    a = np.asarray(v)
    if a.ndim:
        raise InvalidParameterError(
            f"{what} = {short(v)}: expected {expected}, not an array of shape {a.shape}"
        )
    if a.dtype.kind in _KINDS:
        raise InvalidParameterError(f"{what} = {short(v)}: expected {expected}, not "
                                    f"{_KINDS[a.dtype.kind]}")  # fmt: skip
    return a[()]


def real(
    what: str, v: object, *, finite: bool = True, lo: float | None = None, strict: bool = False
) -> float:
    """``v`` as a float, or an InvalidParameterError naming ``what`` (``"Motor: viscous"``).

    NaN is refused always, +-inf unless ``finite=False``; with ``lo`` the value must be at least
    ``lo`` (above it when ``strict``)."""
    if type(v) is float:  # the common case, without the checks below
        f = v
    else:
        x = _unwrap(what, v, "a real number")
        why = _not_number(x)
        if why is not None:
            raise InvalidParameterError(f"{what} = {short(v)}: expected a real number, not {why}")
        try:
            f = float(x)  # type: ignore[arg-type]
        except OverflowError:  # an int (or a fraction) beyond double range
            f = math.inf if x > 0 else -math.inf  # type: ignore[operator]
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{what} = {short(v)}: expected a real number") from None
    if math.isnan(f):
        raise InvalidParameterError(f"{what} = {short(v)} must be a number, not NaN")
    if finite and math.isinf(f):
        raise InvalidParameterError(f"{what} = {short(v)} must be finite")
    if lo is not None and (f < lo or (strict and f == lo)):
        raise InvalidParameterError(f"{what} = {short(v)} must be {'>' if strict else '>='} {lo}")
    return f


def _bound(x: int) -> str:
    """``x`` as a power of two where it is one, or one less (``2**63 - 1``), else in digits."""
    for k, s in ((x, ""), (x + 1, " - 1")):
        if k >= 2**20 and k & (k - 1) == 0:
            return f"2**{k.bit_length() - 1}{s}"
    return str(x)


def count(what: str, v: object, *, lo: int = 0, hi: int = 2**63 - 1) -> int:
    """``v`` as an int in ``[lo, hi]``: a Python or numpy integer, an integral float or a 0-d
    array of one (not a bool); or an InvalidParameterError naming ``what`` and the range."""
    if type(v) is int:
        i = v
    else:
        x = _unwrap(what, v, "an integer")
        if isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)):
            i = int(x)
        elif isinstance(x, (float, np.floating)) and math.isfinite(x) and float(x).is_integer():
            i = int(x)
        else:
            why = _not_number(x)
            raise InvalidParameterError(
                f"{what} = {short(v)}: expected an integer from {_bound(lo)} to {_bound(hi)}"
                + (f", not {why}" if why is not None else "")
            )
    if not lo <= i <= hi:
        raise InvalidParameterError(
            f"{what} = {short(v)}: expected an integer from {_bound(lo)} to {_bound(hi)}"
        )
    return i


def _refuse(what: str, v: object, expected: str, why: str | None = None) -> NoReturn:
    raise InvalidParameterError(
        f"{what} = {short(v)}: expected {expected}" + (f", not {why}" if why else "")
    )


def _leaf_reason(v: Sequence[object]) -> str | None:
    """Why a (nested) list or tuple is not an array of numbers although numpy may convert it
    (a bool among numbers becomes 1): its first refused leaf's reason."""
    types = set(map(type, v))
    for t in (bool, np.bool_):
        if t in types:
            return "booleans"
    for x in v:
        if isinstance(x, (list, tuple)):
            why = _leaf_reason(x)
            if why is not None:
                return why
        elif isinstance(x, np.ndarray) and x.dtype.kind in _KINDS:
            return _KINDS[x.dtype.kind]
    return None


def _from_objects(what: str, v: object, a: np.ndarray, expected: str) -> FloatArray:
    """An object array's elements, each a real number (as :func:`real` takes it)."""
    out = np.empty(a.shape)
    flat = out.reshape(-1)
    for i, x in enumerate(a.reshape(-1)):
        why = _not_number(x)
        if why is None and not isinstance(x, (list, tuple, dict, set)) \
                and not hasattr(x, "__array__"):  # fmt: skip
            try:
                flat[i] = float(x)
                continue
            except OverflowError:  # an int beyond double range
                flat[i] = math.inf if x > 0 else -math.inf
                continue
            except (TypeError, ValueError):
                pass
        elif isinstance(x, np.generic) and why is None:
            flat[i] = float(x)
            continue
        _refuse(what, v, expected, why or f"a {type(x).__name__}")
    return out


def array(
    what: str,
    v: object,
    *,
    shape: tuple[int | None, ...] | None = None,
    expected: str | None = None,
    finite: bool = False,
    copy: bool = False,
) -> FloatArray:
    """``v`` as a C-contiguous float64 array (copied when needed, or always with ``copy``), or
    an InvalidParameterError naming ``what`` and ``expected`` (by default the shape).

    ``shape``: the shape required (None for any length along an axis, e.g. ``(None, 3)``); it
    says nothing of the shape when omitted. ``finite``: NaN and +-inf are refused."""
    if expected is None:
        expected = "an array of real numbers" if shape is None else (
            "a number" if shape == () else
            f"{shape[0]} numbers" if len(shape) == 1 and shape[0] is not None else
            "an array of shape ({}) of real numbers".format(
                ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1
                                                                          else "")))  # fmt: skip
    if isinstance(v, np.ndarray):
        a: np.ndarray = v
    else:
        why = _not_number(v)
        if why is None and isinstance(v, (list, tuple)):
            why = _leaf_reason(v)
        if why is not None:
            _refuse(what, v, expected, why)
        try:
            a = np.asarray(v)
        except ValueError as e:  # numpy's "inhomogeneous shape": rows of different lengths
            _refuse(what, v, expected, "a ragged nested list (rows of different lengths)"
                    if "inhomogeneous" in str(e) or "sequence" in str(e) else None)  # fmt: skip
        except (TypeError, OverflowError):
            _refuse(what, v, expected)
    kind = a.dtype.kind
    if kind == "O":
        out = _from_objects(what, v, a, expected)
    elif kind in "iuf":
        # (not ascontiguousarray, which makes a 0-d array 1-d)
        out = np.array(a, dtype=np.float64, order="C", copy=True) if copy else \
            np.asarray(a, dtype=np.float64, order="C")  # fmt: skip
    else:
        _refuse(what, v, expected, _KINDS.get(kind, f"an array of dtype {a.dtype}"))
    if shape is not None and (
        out.ndim != len(shape)
        or any(s is not None and s != n for s, n in zip(shape, out.shape, strict=True))
    ):
        _refuse(what, v, expected, f"an array of shape {out.shape}")
    if finite and not np.all(np.isfinite(out)):
        _refuse(what, v, expected, "NaN or infinite values")
    return out


def callable_as(what: str, fn: object, n: int, call: str) -> None:
    """Refuse ``fn`` unless it is callable with ``n`` positional arguments, as the package will
    call it (``call`` names them: ``"progress(done, total)"``), before any work starts. A
    callable whose signature Python cannot read (some builtins) is taken as it is."""
    if not callable(fn):
        raise InvalidParameterError(f"{what} = {short(fn)}: expected a callable {call}")
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return
    try:
        sig.bind(*range(n))
    except TypeError as e:
        raise InvalidParameterError(
            f"{what} = {short(fn)}: cannot be called as {call} ({e}); give a callable that "
            f"takes {n} positional argument{'s' if n != 1 else ''}"
        ) from None
