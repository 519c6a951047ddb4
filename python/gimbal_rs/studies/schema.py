"""The one TOML validator of gimbal_rs's config files (scenarios and Monte Carlo studies).

Reading a file's text into plain data (with a nesting limit) and checking each value against what
its key expects. Every problem is a :class:`ScenarioError` whose message names the file, the key,
what was expected and what was found, in one form: ``FILE: KEY: expected WHAT, found WHAT``.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .._files import MAX_CONFIG_BYTES
from .._validate import short
from ..errors import InvalidParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 only
    import tomli as tomllib

if TYPE_CHECKING:
    from typing import TypeGuard

__all__ = [
    "ScenarioError",
    "MAX_DEPTH",
    "MAX_TABLES",
    "parse",
    "describe",
    "is_number",
    "Validator",
]

#: How deeply tables and arrays may nest in a config file (the deepest shipped file uses 5); a
#: dotted key (``a.b.c = 1``) may have at most this many parts.
MAX_DEPTH = 32

#: The most tables (``[t]``, ``[[t]]``, ``{...}``) a config file may hold (the shipped ones have
#: at most a few dozen).
MAX_TABLES = 10_000


class ScenarioError(InvalidParameterError):
    """A scenario or study file is invalid: unreadable, an unknown key, a wrong type, a missing
    value or a physically impossible one. The message names the file, the key, what was expected
    and what was found. It is an :class:`InvalidParameterError` (so also a ``ValueError``)."""


def parse(text: str, source: str) -> dict[str, Any]:
    """The TOML ``text`` as plain data; ``source`` names it in errors. A text longer than
    :data:`~gimbal_rs._files.MAX_CONFIG_BYTES`, a dotted key of more than :data:`MAX_DEPTH`
    parts (checked before parsing: TOML parsers spend memory growing with the square of a
    dotted key's length), nesting deeper than :data:`MAX_DEPTH` or more than
    :data:`MAX_TABLES` tables are refused with a ScenarioError (never a RecursionError)."""
    if len(text) > MAX_CONFIG_BYTES:
        raise ScenarioError(
            f"{source}: {len(text)} characters, more than the {MAX_CONFIG_BYTES} a config file "
            "may hold; put long tables in a CSV file (a spline's file = ...)"
        )
    _check_dotted_keys(source, text)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML: {e}") from None
    except RecursionError:
        raise _too_deep(source, "the document") from None
    _check_depth(source, doc)
    return doc


def _too_deep(source: str, key: str) -> ScenarioError:
    return ScenarioError(
        f"{source}: {key}: tables and arrays nest more than {MAX_DEPTH} levels deep; no config "
        "needs that many (flatten the nesting, e.g. one 'sum' profile with many terms)"
    )


#: TOML's tokens as far as dotted keys go: strings and comments (skipped whole, so that dots
#: inside them do not count), bare words, dots, blanks; anything else ends a dotted key.
_TOKENS = re.compile(
    r'''(?P<str>"""(?:[^\\]|\\.)*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|'[^'\n]*')'''
    r"|(?P<comment>#[^\n]*)|(?P<word>[A-Za-z0-9_+-]+)|(?P<dot>\.)|(?P<blank>[ \t]+)|(?P<other>.|\n)"
)


def _check_dotted_keys(source: str, text: str) -> None:
    """Refuse a dotted key of more than MAX_DEPTH parts, in one pass over the text."""
    dots, start = 0, -1
    for m in _TOKENS.finditer(text):
        kind = m.lastgroup
        if kind == "dot":
            dots += 1
            if dots >= MAX_DEPTH:
                line = text.count("\n", 0, start) + 1
                raise ScenarioError(
                    f"{source}: line {line}: the dotted key {short(text[start : start + 60], 50)} "
                    f"has more than {MAX_DEPTH} parts; no config needs that many"
                )
        elif kind in ("word", "str"):
            start = m.start() if start < 0 else start
        elif kind in ("other", "comment"):
            dots, start = 0, -1


def _check_depth(source: str, doc: object) -> None:
    """Refuse nesting beyond MAX_DEPTH and more than MAX_TABLES tables (iteratively: no
    recursion on hostile input)."""
    stack: list[tuple[object, str, int]] = [(doc, "", 0)]
    tables = 0
    while stack:
        v, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise _too_deep(source, key)
        if isinstance(v, dict):
            tables += 1
            if tables > MAX_TABLES:
                raise ScenarioError(
                    f"{source}: {key or 'the document'}: more than {MAX_TABLES} tables in one "
                    "file; no config needs that many (split the study into several files)"
                )
            stack.extend((x, f"{key}.{k}" if key else str(k), depth + 1) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((x, f"{key}[{i}]", depth + 1) for i, x in enumerate(v))


def describe(v: object) -> str:
    """A found value, as error messages quote it ("the string 'heavy'", "int 3")."""
    if isinstance(v, dict):
        return "a table" if not v else f"a table with keys {', '.join(map(str, v))}"
    if isinstance(v, list):
        return f"an array {short(v, 60)}"
    if isinstance(v, bool):
        return f"the boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"the string {short(v, 60)}"
    return f"{type(v).__name__} {short(v, 60)}"


def is_number(v: object) -> TypeGuard[int | float]:
    """An int or float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Validator:
    """Checks the values of one file; every error names ``source`` and the dotted key."""

    #: The file's angle unit in rad (``angle_unit = "deg"``: pi / 180): every angle the file
    #: gives, a sine's phase included, is converted by it.
    unit: float = 1.0

    def __init__(self, source: str) -> None:
        self.source = source
        #: The sub-floor rtols warned about while loading this file (once per load).
        self.rtol_warned: set[float] = set()

    def error(self, key: str, message: str) -> ScenarioError:
        """A ScenarioError ``SOURCE: KEY: message``."""
        return ScenarioError(f"{self.source}: {key}: {message}")

    def solver_rule(self, key: str, opts: Mapping[str, Any]) -> None:
        """The one rule of the integrator's options over a [solver] table's numbers ``opts``
        (defaults filled in): the core's, as ``simulate`` applies it, so a file and the API
        refuse the same values with the same message; the error names the key."""
        from ..errors import InvalidParameterError
        from ..simulate import solver_options

        try:
            solver_options(opts["rtol"], opts["atol"], opts.get("first_step"), opts["max_step"],
                           opts["max_steps"], warned=self.rtol_warned)  # fmt: skip
        except InvalidParameterError as e:
            name = next((k for k in opts if str(e).startswith(f"invalid {k} ")), None)
            raise self.error(f"{key}.{name}" if name else key, str(e)) from None

    def fail(self, key: str, expected: str, found: object) -> ScenarioError:
        """``SOURCE: KEY: expected EXPECTED, found FOUND``."""
        return self.error(key, f"expected {expected}, found {describe(found)}")

    def missing(self, key: str, expected: str) -> ScenarioError:
        return self.error(key, f"missing; expected {expected}")

    def check_keys(
        self, key: str, table: Mapping[str, Any], allowed: Sequence[str], hint: str = ""
    ) -> None:
        """Refuse keys of ``table`` not in ``allowed`` (with a did-you-mean)."""
        for k in table:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                where = f"{key}.{k}" if key else k
                msg = f"unknown key; expected one of: {', '.join(allowed)}"
                if close:
                    msg += f" (did you mean {close[0]!r}?)"
                if hint:
                    msg += f"; {hint}"
                raise self.error(where, msg)

    def table(self, key: str, v: object) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise self.fail(key, "a table", v)
        return v

    def number(
        self,
        key: str,
        v: object,
        *,
        lo: float | None = None,
        lo_open: bool = False,
        hi: float | None = None,
    ) -> float:
        """A finite number, optionally ``>= lo`` (``> lo`` with ``lo_open``) and ``< hi``."""
        cond = ""
        if lo is not None:
            cond = f" {'>' if lo_open else '>='} {lo:g}"
        if hi is not None:
            cond += f"{' and' if cond else ''} < {hi:g}"
        expected = f"a finite number{cond}"
        if not is_number(v) or not math.isfinite(float(v)):
            raise self.fail(key, expected, v)
        f = float(v)
        if lo is not None and (f <= lo if lo_open else f < lo):
            raise self.fail(key, expected, v)
        if hi is not None and f >= hi:
            raise self.fail(key, expected, v)
        return f

    def integer(self, key: str, v: object, *, lo: int, hi: int | None = None) -> int:
        expected = f"an integer >= {lo}" + ("" if hi is None else f" and <= {hi}")
        if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
            raise self.fail(key, expected, v)
        return v

    def string(self, key: str, v: object, choices: Sequence[str] | None = None) -> str:
        if not isinstance(v, str) or (choices is not None and v not in choices):
            exp = "a string" if choices is None else "one of " + ", ".join(map(repr, choices))
            raise self.fail(key, exp, v)
        return v

    def boolean(self, key: str, v: object) -> bool:
        if not isinstance(v, bool):
            raise self.fail(key, "true or false", v)
        return v

    def vector(self, key: str, v: object, n: int | None = None) -> list[float]:
        """A non-empty array of finite numbers (of length ``n`` if given)."""
        exp = f"an array of {n} numbers" if n else "an array of numbers"
        if not isinstance(v, list) or (n is not None and len(v) != n) or not v:
            raise self.fail(key, exp, v)
        for i, x in enumerate(v):
            if not is_number(x) or not math.isfinite(float(x)):
                raise self.fail(f"{key}[{i}]", "a finite number", x)
        return [float(x) for x in v]
