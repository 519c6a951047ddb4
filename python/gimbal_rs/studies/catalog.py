"""The shipped config files (package data): single-run scenarios in ``gimbal_rs/scenarios/`` and
Monte Carlo studies in ``gimbal_rs/scenarios/montecarlo/``, and finding a config by shipped name
or by path."""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

from .._files import MAX_CONFIG_BYTES, read_text
from .schema import ScenarioError

__all__ = [
    "BUILTIN_STUDY",
    "SCENARIO",
    "MONTECARLO",
    "builtin_names",
    "builtin_text",
    "ConfigText",
    "find",
]

#: The scenarios ``gimbal-rs run`` runs with no arguments, in this order.
BUILTIN_STUDY = (
    "balance", "release", "base_push", "base_tilt", "gimbal_lock", "handheld", "sizing",
    "stabilised", "tune",
)  # fmt: skip

#: The kinds of shipped config: single-run scenarios and Monte Carlo studies.
SCENARIO = "scenario"
MONTECARLO = "montecarlo"
_FOLDERS = {SCENARIO: ("scenarios",), MONTECARLO: ("scenarios", "montecarlo")}
_WHAT = {SCENARIO: "scenario", MONTECARLO: "Monte Carlo study"}


def _folder(kind: str) -> Traversable:
    root = resources.files("gimbal_rs")
    for part in _FOLDERS[kind]:
        root = root / part
    return root


def builtin_names(kind: str = SCENARIO) -> list[str]:
    """Names of the shipped configs of ``kind`` (``"scenario"`` or ``"montecarlo"``); scenarios
    in the order of :data:`BUILTIN_STUDY` first, the rest sorted."""
    names = sorted(p.name[:-5] for p in _folder(kind).iterdir() if p.name.endswith(".toml"))
    order = {n: i for i, n in enumerate(BUILTIN_STUDY)} if kind == SCENARIO else {}
    return sorted(names, key=lambda n: (order.get(n, len(order)), n))


def builtin_text(name: str, kind: str = SCENARIO) -> str:
    """The TOML text of the shipped config ``name`` of ``kind``."""
    if name not in builtin_names(kind):
        raise ScenarioError(_unknown(name, kind))
    return (_folder(kind) / f"{name}.toml").read_text("utf-8")


def _unknown(name: str, kind: str) -> str:
    names = builtin_names(kind)
    other = MONTECARLO if kind == SCENARIO else SCENARIO
    others = builtin_names(other)
    msg = f"no shipped {_WHAT[kind]} and no file named {name!r}; shipped: {', '.join(names)}"
    starts = [n for n in names + others if name and n.startswith(name)]
    hint = starts[:1] or difflib.get_close_matches(name, names + others, n=1)
    if not hint:
        return msg
    if hint[0] in names:
        return msg + f" (did you mean {hint[0]!r}?)"
    return msg + f" ({hint[0]!r} is a shipped {_WHAT[other]})"


@dataclass(frozen=True)
class ConfigText:
    """A config's text, the name errors call it by, its default name and the folder that its
    relative paths (CSV files) start from."""

    text: str
    source: str
    name: str
    base_dir: Path


def find(name_or_path: str | os.PathLike[str], kind: str = SCENARIO) -> ConfigText:
    """Read a config: a path to a TOML file, or the name of a shipped one of ``kind``.

    Raises
    ------
    ScenarioError
        No such file or shipped config, or the file cannot be read.
    """
    s = os.fspath(name_or_path)
    p = Path(s)
    if p.suffix == ".toml" or p.exists() or os.sep in s or "/" in s:
        try:
            text = read_text(p, MAX_CONFIG_BYTES)
        except FileNotFoundError:
            raise ScenarioError(f"{s}: no such {_WHAT[kind]} file") from None
        except (OSError, UnicodeDecodeError) as e:
            why = e.strerror if isinstance(e, OSError) and e.strerror else e
            raise ScenarioError(f"{s}: cannot read the file: {why}") from None
        return ConfigText(text, s, p.stem, p.absolute().parent)
    if s in builtin_names(kind):
        folder = Path(str(_folder(kind)))
        return ConfigText(builtin_text(s, kind), f"builtin:{s}", s, folder)
    raise ScenarioError(_unknown(s, kind))
