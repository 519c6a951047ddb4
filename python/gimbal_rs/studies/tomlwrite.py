"""A small TOML writer: enough for a resolved scenario (:meth:`Scenario.resolved`), which must
load back to the same runs (floats written with repr, so exactly)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["to_toml"]


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _str(k)


def _str(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    return f'"{out}"'


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        r = repr(f)
        return r if ("." in r or "e" in r or "n" in r) else r + ".0"
    if isinstance(v, str):
        return _str(v)
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def to_toml(doc: Mapping[str, Any]) -> str:
    """Serialise a document of tables, arrays of tables and plain values as TOML (sub-tables
    become ``[a.b]`` headers, deeper tables inline)."""
    lines: list[str] = []

    def emit_table(prefix: str, t: Mapping[str, Any], header: str) -> None:
        plain = {k: v for k, v in t.items() if not _is_section(v)}
        subs = {k: v for k, v in t.items() if _is_section(v)}
        if header:
            lines.append("")
            lines.append(header)
        for k, v in plain.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs.items():
            name = f"{prefix}{_key(k)}"
            if isinstance(v, list):
                for item in v:
                    emit_table(name + ".", item, f"[[{name}]]")
            else:
                emit_table(name + ".", v, f"[{name}]")

    emit_table("", doc, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_section(v: object) -> bool:
    if isinstance(v, Mapping):
        return True
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)
