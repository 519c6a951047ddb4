"""Scenario files (TOML): load and validate them, run their variants, write a study folder.

A scenario is a TOML file holding the parameters (a preset plus overrides), the base mode and its
profiles, the initial state, the time grid, solver tolerances and what to plot. It may hold
several ``[[variant]]`` tables that override any of those sections key by key (a variant that
names another base ``mode`` or params ``preset`` starts that table afresh) and are run and plotted
together. Everything is validated when the file is loaded, before anything runs: every problem is
a :class:`ScenarioError` that names the file, the key, what was expected and what was found.

>>> from gimbal_rs import scenario
>>> "balance" in scenario.builtin_names()
True
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import profiles as _profiles
from .base import Base, FixedBase, ForceDrivenBase, PrescribedBase
from .errors import GimbalError, InvalidParameterError, SingularMassMatrixError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 only
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = [
    "ScenarioError",
    "Scenario",
    "Variant",
    "OutputSpec",
    "VariantRun",
    "ScenarioRun",
    "PLOT_KINDS",
    "BUILTIN_STUDY",
    "builtin_names",
    "builtin_text",
    "load",
    "loads",
    "run_scenario",
    "run_variant",
    "run_study",
    "write_study",
    "to_toml",
]


class ScenarioError(GimbalError, ValueError):
    """A scenario file is invalid: unreadable, an unknown key, a wrong type, a missing value or a
    physically impossible one. The message names the file, the key, what was expected and what
    was found."""


#: The figures a scenario may ask for in ``[output] plots`` (see :mod:`gimbal_rs.plot`).
PLOT_KINDS = ("angles", "rates", "direction", "camera_force", "energy", "lock", "base", "forces")

#: The scenarios ``gimbal-rs run`` runs with no arguments, in this order.
BUILTIN_STUDY = ("balance", "release", "base_push", "base_tilt", "gimbal_lock", "handheld")

_ANGLE_COORDS = ("rho", "phi", "psi")
_SCALAR_PARAMS = ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0")
_MASSES = {"m1", "m2", "m3", "mc"}
_INERTIA_BODY = {"I2": "m2", "I3": "m3", "Ic": "mc"}
_PRESETS = ("default", "balanced")
_BASE_MODES = ("fixed", "force", "prescribed")
_BASE_KEYS = {
    "fixed": ("theta",),
    "force": ("force", "theta"),
    "prescribed": ("px", "py", "pz", "roll", "pitch", "yaw"),
}
_ANGLE_CHANNELS = {"theta", "roll", "pitch", "yaw"}
_EXPECT = ("ok", "singular")

# -- the schema --------------------------------------------------------------------------------
_TOP_KEYS = (
    "name",
    "title",
    "description",
    "angle_unit",
    "params",
    "base",
    "initial",
    "time",
    "solver",
    "output",
    "variant",
)
_VARIANT_KEYS = ("label", "description", "expect", "params", "base", "initial", "time", "solver")
_PARAM_KEYS = ("preset", *_SCALAR_PARAMS, "camera_offset", "I2", "I3", "Ic", "damping")
_INITIAL_KEYS = ("rho", "phi", "psi", "x", "rho_dot", "phi_dot", "psi_dot", "x_dot")
_TIME_KEYS = ("t_start", "t_end", "n_out", "dt")
_SOLVER_KEYS = ("rtol", "atol", "first_step", "max_step", "max_steps")
_OUTPUT_KEYS = ("plots", "animate", "stills", "frames", "oscillation", "csv")
_PROFILE_KINDS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    # kind: (required keys, optional keys with defaults); every kind also takes ``scale``.
    "constant": (("value",), {}),
    "sine": (("amplitude", "frequency"), {"phase": 0.0, "offset": 0.0}),
    "sum_of_sines": (("amplitudes", "frequencies"), {"phases": None, "offset": 0.0}),
    "smooth_step": (("t0", "t1"), {"v0": 0.0, "v1": 1.0}),
    "step": (("t0",), {"v1": 1.0, "v0": 0.0}),
    "pulse": (("t0", "width"), {"amplitude": 1.0}),
    "spline": (("t", "values"), {}),
    "sum": (("terms",), {}),
}
_DEFAULT_N_OUT = 1001
_DEFAULT_FRAMES = 72


# -- the resolved objects ----------------------------------------------------------------------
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
    """

    plots: tuple[str, ...] = ("angles", "camera_force", "energy")
    animate: str | None = None
    stills: tuple[float, ...] = ()
    frames: int = _DEFAULT_FRAMES
    oscillation: bool = False
    csv: bool = True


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
        Keyword options passed to ``simulate`` (rtol, atol, ...).
    expect : str
        ``"ok"`` or ``"singular"`` (the run must raise SingularMassMatrixError: it is a finding).
    description : str
        Free text for the summary.
    config : dict
        The resolved variant as plain TOML-ready data (SI units, radians).
    """

    label: str
    params: Any
    base: Base
    q0: NDArray[np.float64]
    qd0: NDArray[np.float64]
    t_eval: NDArray[np.float64]
    solver: dict[str, float | int]
    expect: str
    description: str
    config: dict[str, Any]

    @property
    def t_span(self) -> tuple[float, float]:
        return float(self.t_eval[0]), float(self.t_eval[-1])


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
    """

    name: str
    title: str
    description: str
    source: str
    variants: tuple[Variant, ...]
    output: OutputSpec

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
        out["variant"] = [copy.deepcopy(v.config) for v in self.variants]
        return out

    def with_horizon(self, t_end: float | None = None, frames: int | None = None) -> Scenario:
        """A copy with a shorter time span (the grid keeps its spacing) and/or fewer frames:
        for quick checks and tests."""
        variants = self.variants
        if t_end is not None:
            if not (math.isfinite(t_end) and t_end > 0):
                raise ScenarioError(f"{self.source}: t_end override = {t_end!r}: expected > 0")
            new = []
            for v in variants:
                t = v.t_eval
                if t_end < t[-1]:
                    keep = t[t <= t[0] + t_end]
                    if keep.size < 2:
                        keep = np.linspace(t[0], t[0] + t_end, 2)
                    cfg = copy.deepcopy(v.config)
                    cfg["time"] = {
                        "t_start": float(keep[0]),
                        "t_end": float(keep[-1]),
                        "n_out": int(keep.size),
                    }
                    keep = np.linspace(keep[0], keep[-1], keep.size)
                    v = Variant(
                        v.label,
                        v.params,
                        v.base,
                        v.q0,
                        v.qd0,
                        keep,
                        v.solver,
                        v.expect,
                        v.description,
                        cfg,
                    )
                new.append(v)
            variants = tuple(new)
        out = self.output
        tmax = max(v.t_span[1] for v in variants)
        stills = tuple(s for s in out.stills if s <= tmax)
        out = OutputSpec(
            out.plots,
            out.animate,
            stills,
            out.frames if frames is None else max(2, int(frames)),
            out.oscillation,
            out.csv,
        )
        return Scenario(self.name, self.title, self.description, self.source, variants, out)


# -- loading -----------------------------------------------------------------------------------
def builtin_names() -> list[str]:
    """Names of the shipped scenarios (package data ``gimbal_rs/scenarios/*.toml``), sorted in
    the order of :data:`BUILTIN_STUDY` first."""
    root = resources.files("gimbal_rs") / "scenarios"
    names = sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))
    order = {n: i for i, n in enumerate(BUILTIN_STUDY)}
    return sorted(names, key=lambda n: (order.get(n, len(order)), n))


def builtin_text(name: str) -> str:
    """The TOML text of the shipped scenario ``name``."""
    if name not in builtin_names():
        raise ScenarioError(_unknown_scenario(name))
    return (resources.files("gimbal_rs") / "scenarios" / f"{name}.toml").read_text("utf-8")


def _unknown_scenario(name: str) -> str:
    names = builtin_names()
    hint = difflib.get_close_matches(name, names, n=1)
    msg = f"no shipped scenario and no file named {name!r}; shipped: {', '.join(names)}"
    return msg + (f" (did you mean {hint[0]!r}?)" if hint else "")


def load(name_or_path: str | os.PathLike[str]) -> Scenario:
    """Load and validate a scenario: a shipped name (``"balance"``) or a path to a TOML file.

    Raises
    ------
    ScenarioError
        The file is missing, unreadable or invalid; the message names the file and the key.
    """
    s = os.fspath(name_or_path)
    p = Path(s)
    if p.suffix == ".toml" or p.exists() or os.sep in s or "/" in s:
        try:
            text = p.read_text("utf-8")
        except FileNotFoundError:
            if p.suffix != ".toml" and s in builtin_names():  # pragma: no cover - odd names only
                return loads(builtin_text(s), source=f"builtin:{s}", default_name=s)
            raise ScenarioError(f"{s}: no such scenario file") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError(f"{s}: cannot read the file: {e}") from None
        return loads(text, source=s, default_name=p.stem)
    if s in builtin_names():
        return loads(builtin_text(s), source=f"builtin:{s}", default_name=s)
    raise ScenarioError(_unknown_scenario(s))


def loads(text: str, *, source: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse and validate scenario TOML ``text``; ``source`` names it in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML: {e}") from None
    return _Loader(source).scenario(doc, default_name)


def _describe(v: object) -> str:
    if isinstance(v, dict):
        return "a table" if not v else f"a table with keys {', '.join(map(str, v))}"
    if isinstance(v, list):
        return f"an array {_short(v)}"
    if isinstance(v, bool):
        return f"the boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"the string {v!r}"
    return f"{type(v).__name__} {v!r}"


def _short(v: object) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Loader:
    """Validates one document; every error names ``source`` and the dotted key."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.deg = False

    # -- error helpers -------------------------------------------------------------------------
    def fail(self, key: str, expected: str, found: object) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: expected {expected}, found {_describe(found)}")

    def check_keys(
        self, key: str, table: Mapping[str, Any], allowed: Sequence[str], hint: str = ""
    ) -> None:
        for k in table:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                where = f"{key}.{k}" if key else k
                msg = f"{self.source}: {where}: unknown key; expected one of: {', '.join(allowed)}"
                if close:
                    msg += f" (did you mean {close[0]!r}?)"
                if hint:
                    msg += f"; {hint}"
                raise ScenarioError(msg)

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
        cond = ""
        if lo is not None:
            cond = f" {'>' if lo_open else '>='} {lo:g}"
        if hi is not None:
            cond += f"{' and' if cond else ''} < {hi:g}"
        expected = f"a finite number{cond}"
        if not _is_number(v) or not math.isfinite(float(v)):  # type: ignore[arg-type]
            raise self.fail(key, expected, v)
        f = float(v)  # type: ignore[arg-type]
        if lo is not None and (f <= lo if lo_open else f < lo):
            raise self.fail(key, expected, v)
        if hi is not None and f >= hi:
            raise self.fail(key, expected, v)
        return f

    def integer(self, key: str, v: object, *, lo: int) -> int:
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise self.fail(key, f"an integer >= {lo}", v)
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
        exp = f"an array of {n} numbers" if n else "an array of numbers"
        if not isinstance(v, list) or (n is not None and len(v) != n) or not v:
            raise self.fail(key, exp, v)
        for i, x in enumerate(v):
            if not _is_number(x) or not math.isfinite(float(x)):
                raise self.fail(f"{key}[{i}]", "a finite number", x)
        return [float(x) for x in v]

    # -- the document --------------------------------------------------------------------------
    def scenario(self, doc: dict[str, Any], default_name: str) -> Scenario:
        self.check_keys("", doc, _TOP_KEYS)
        name = self.string("name", doc.get("name", default_name))
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
            raise self.fail("name", "letters, digits, '_', '-' or '.' (it names a folder)", name)
        title = self.string("title", doc.get("title", name))
        description = self.string("description", doc.get("description", "")).strip()
        unit = self.string("angle_unit", doc.get("angle_unit", "rad"), ("rad", "deg"))
        self.deg = unit == "deg"
        common: dict[str, dict[str, Any]] = {
            k: self.table(k, doc[k])
            for k in ("params", "base", "initial", "time", "solver")
            if k in doc
        }
        raw_variants = doc.get("variant", [{"label": name}])
        if not isinstance(raw_variants, list) or not raw_variants:
            raise self.fail(
                "variant", "an array of tables ([[variant]]), at least one", raw_variants
            )
        variants: list[Variant] = []
        labels: set[str] = set()
        for i, rv in enumerate(raw_variants):
            key = f"variant[{i}]"
            rv = self.table(key, rv)
            self.check_keys(key, rv, _VARIANT_KEYS)
            if "label" not in rv:
                raise ScenarioError(
                    f"{self.source}: {key}.label: missing; every variant needs a "
                    "unique label (it names the legend entry and the data file)"
                )
            label = self.string(f"{key}.label", rv["label"])
            if not label.strip() or label in labels:
                raise self.fail(f"{key}.label", "a unique, non-empty label", label)
            labels.add(label)
            key = f"variant[{i}] ({label!r})"
            variants.append(self.variant(key, label, common, rv))
        output = self.output(doc.get("output", {}), variants)
        return Scenario(name, title, description, self.source, tuple(variants), output)

    def variant(
        self, key: str, label: str, common: dict[str, dict[str, Any]], rv: dict[str, Any]
    ) -> Variant:
        merged: dict[str, dict[str, Any]] = {}
        for sec in ("params", "base", "initial", "time", "solver"):
            top = dict(common.get(sec, {}))
            own = self.table(f"{key}.{sec}", rv[sec]) if sec in rv else {}
            # A different base mode or parameter preset replaces the scenario's table: its
            # keys belong to the other mode, its overrides to the other preset.
            if sec == "base" and "mode" in own and own["mode"] != top.get("mode", "fixed"):
                top = {}
            if (
                sec == "params"
                and "preset" in own
                and own["preset"] != top.get("preset", "default")
            ):
                top = {}
            top.update(own)
            merged[sec] = top
        where = {sec: (f"{key}.{sec}" if sec in rv else sec) for sec in merged}
        expect = self.string(f"{key}.expect", rv.get("expect", "ok"), _EXPECT)
        description = self.string(f"{key}.description", rv.get("description", "")).strip()
        params, pcfg = self.params(where["params"], merged["params"], label)
        base, bcfg = self.base(where["base"], merged["base"])
        q0, qd0, icfg = self.initial(where["initial"], merged["initial"], base)
        t_eval, tcfg = self.time(where["time"], merged["time"])
        solver = self.solver(where["solver"], merged["solver"], t_eval)
        config: dict[str, Any] = {"label": label}
        if description:
            config["description"] = description
        config.update(
            expect=expect, params=pcfg, base=bcfg, initial=icfg, time=tcfg, solver=dict(solver)
        )
        return Variant(label, params, base, q0, qd0, t_eval, solver, expect, description, config)

    # -- params --------------------------------------------------------------------------------
    def params(self, key: str, t: dict[str, Any], label: str) -> tuple[Any, dict[str, Any]]:
        from .params import GimbalParams, box_inertia, cylinder_inertia

        self.check_keys(key, t, _PARAM_KEYS)
        preset = self.string(f"{key}.preset", t.get("preset", "default"), _PRESETS)
        kw: dict[str, Any] = {}
        for k in _SCALAR_PARAMS:
            if k in t:
                if k in _MASSES:
                    kw[k] = self.number(f"{key}.{k}", t[k], lo=0.0, lo_open=k == "mc")
                elif k == "h0":
                    kw[k] = self.number(f"{key}.{k}", t[k])
                else:
                    kw[k] = self.number(f"{key}.{k}", t[k], lo=0.0)
        if "camera_offset" in t:
            kw["camera_offset"] = self.vector(f"{key}.camera_offset", t["camera_offset"], 3)
        if "damping" in t:
            d = t["damping"]
            if _is_number(d):
                d = [d, d, d]
            vals = self.vector(f"{key}.damping", d, 3)
            for i, x in enumerate(vals):
                if x < 0:
                    raise self.fail(
                        f"{key}.damping[{i}]", "a damping coefficient >= 0 (N m s/rad)", x
                    )
            kw["damping"] = vals
        masses = {"m2": kw.get("m2", 0.25), "m3": kw.get("m3", 0.25), "mc": kw.get("mc", 0.80)}
        for k, body in _INERTIA_BODY.items():
            if k in t:
                kw[k] = self.inertia(
                    f"{key}.{k}", t[k], masses[body], box_inertia, cylinder_inertia
                )
        try:
            params = GimbalParams.balanced(**kw) if preset == "balanced" else GimbalParams(**kw)
        except (InvalidParameterError, ValueError, TypeError) as e:
            raise ScenarioError(f"{self.source}: {key}: impossible parameters: {e}") from None
        cfg = params.to_dict()
        return params, cfg

    def inertia(
        self, key: str, v: object, mass: float, box: Callable[..., Any], cyl: Callable[..., Any]
    ) -> Any:
        exp = (
            "a 3x3 array, 3 principal moments [Ixx, Iyy, Izz] (kg m^2), {box = [lx, ly, lz]} "
            "or {cylinder = [radius, height], axis = 'x'|'y'|'z'} (m; the body's own mass)"
        )
        if isinstance(v, dict):
            if "box" in v:
                self.check_keys(key, v, ("box", "mass"))
                m = self.number(f"{key}.mass", v.get("mass", mass), lo=0.0)
                lx, ly, lz = self.vector(f"{key}.box", v["box"], 3)
                for i, x in enumerate((lx, ly, lz)):
                    if x < 0:
                        raise self.fail(f"{key}.box[{i}]", "an edge length >= 0 (m)", x)
                return box(m, lx, ly, lz)
            if "cylinder" in v:
                self.check_keys(key, v, ("cylinder", "axis", "mass"))
                m = self.number(f"{key}.mass", v.get("mass", mass), lo=0.0)
                r, h = self.vector(f"{key}.cylinder", v["cylinder"], 2)
                if r < 0 or h < 0:
                    raise self.fail(f"{key}.cylinder", "[radius, height] >= 0 (m)", v["cylinder"])
                axis = self.string(f"{key}.axis", v.get("axis", "z"), ("x", "y", "z"))
                return cyl(m, r, h, axis=axis)
            raise self.fail(key, exp, v)
        if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
            rows = [self.vector(f"{key}[{i}]", r, 3) for i, r in enumerate(v)]
            a = np.array(rows)
            if not np.allclose(a, a.T, rtol=0.0, atol=1e-15 + 1e-9 * np.abs(a).max()):
                raise self.fail(key, "a symmetric inertia tensor", v)
            if np.linalg.eigvalsh(a).min() < -1e-12 * max(1.0, float(np.abs(a).max())):
                raise self.fail(key, "a positive semi-definite inertia tensor", v)
            return a
        if isinstance(v, list) and len(v) == 3:
            d = self.vector(key, v, 3)
            for i, x in enumerate(d):
                if x < 0:
                    raise self.fail(f"{key}[{i}]", "a principal moment >= 0 (kg m^2)", x)
            ixx, iyy, izz = d
            tol = 1e-15
            if ixx + iyy < izz - tol or ixx + izz < iyy - tol or iyy + izz < ixx - tol:
                raise self.fail(
                    key,
                    "principal moments obeying the triangle inequality (Ixx + Iyy >= Izz, ...)",
                    v,
                )
            return np.diag(d)
        raise self.fail(key, exp, v)

    # -- base ----------------------------------------------------------------------------------
    def base(self, key: str, t: dict[str, Any]) -> tuple[Base, dict[str, Any]]:
        mode = self.string(f"{key}.mode", t.get("mode", "fixed"), _BASE_MODES)
        allowed = ("mode", *_BASE_KEYS[mode])
        others = sorted({k for m, ks in _BASE_KEYS.items() if m != mode for k in ks} - set(allowed))
        hint = ""
        bad = [k for k in t if k in others]
        if bad:
            modes = [m for m, ks in _BASE_KEYS.items() if bad[0] in ks]
            hint = f"{bad[0]!r} belongs to base mode {' or '.join(map(repr, modes))}"
            if bad[0] == "theta" and mode == "prescribed":
                hint += " (in the prescribed mode the report's tilt theta is 'pitch')"
        self.check_keys(key, t, allowed, hint)
        cfg: dict[str, Any] = {"mode": mode}
        try:
            if mode == "fixed":
                theta = self.number(f"{key}.theta", t.get("theta", 0.0))
                theta = math.radians(theta) if self.deg else theta
                cfg["theta"] = theta
                return FixedBase(theta), cfg
            chans: dict[str, _profiles.Profile] = {}
            for ch in _BASE_KEYS[mode]:
                if ch in t:
                    prof, pcfg = self.profile(f"{key}.{ch}", t[ch], angle=ch in _ANGLE_CHANNELS)
                    chans[ch] = prof
                    cfg[ch] = pcfg
            if mode == "force":
                return ForceDrivenBase(**chans), cfg  # type: ignore[arg-type]
            return PrescribedBase(**chans), cfg  # type: ignore[arg-type]
        except InvalidParameterError as e:
            raise ScenarioError(f"{self.source}: {key}: {e}") from None

    def profile(self, key: str, v: object, *, angle: bool) -> tuple[_profiles.Profile, Any]:
        """A profile from a number or a table ``{kind = ..., ...}``; returns it and its resolved
        (radian) TOML form."""
        k = math.pi / 180.0 if (angle and self.deg) else 1.0
        if _is_number(v):
            x = self.number(key, v) * k
            return _profiles.constant(x), x
        if not isinstance(v, dict):
            raise self.fail(key, "a number or a profile table {kind = '...', ...}", v)
        if "kind" not in v:
            raise ScenarioError(
                f"{self.source}: {key}.kind: missing; expected one of {', '.join(_PROFILE_KINDS)}"
            )
        kind = self.string(f"{key}.kind", v["kind"], tuple(_PROFILE_KINDS))
        required, optional = _PROFILE_KINDS[kind]
        self.check_keys(key, v, ("kind", *required, *optional, "scale"))
        for r in required:
            if r not in v:
                raise ScenarioError(
                    f"{self.source}: {key}.{r}: missing; a {kind!r} profile "
                    f"needs {', '.join(required)}"
                )
        scale = self.number(f"{key}.scale", v.get("scale", 1.0)) * k
        args: dict[str, Any] = {}
        for name in (*required, *optional):
            val = v.get(name, optional.get(name))
            if name == "terms":
                if not isinstance(val, list) or not val:
                    raise self.fail(f"{key}.terms", "a non-empty array of profiles", val)
                args[name] = [
                    self.profile(f"{key}.terms[{i}]", x, angle=False) for i, x in enumerate(val)
                ]
            elif name in ("amplitudes", "frequencies", "phases", "t", "values"):
                args[name] = None if val is None else self.vector(f"{key}.{name}", val)
            else:
                args[name] = self.number(f"{key}.{name}", val)
        try:
            if kind == "sum":
                prof: _profiles.Profile = _profiles.Sum(tuple(p for p, _ in args["terms"]))
            elif kind == "constant":
                prof = _profiles.constant(args["value"])
            else:
                prof = getattr(_profiles, kind)(**args)
        except InvalidParameterError as e:
            raise ScenarioError(f"{self.source}: {key}: {e}") from None
        cfg: dict[str, Any] = {"kind": kind}
        for name, val in args.items():
            cfg[name] = [c for _, c in val] if name == "terms" else val
        cfg = {n: x for n, x in cfg.items() if x is not None}
        if scale != 1.0:
            prof = prof * scale
            cfg["scale"] = scale
        return prof, cfg

    # -- initial state -------------------------------------------------------------------------
    def initial(
        self, key: str, t: dict[str, Any], base: Base
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
        self.check_keys(key, t, _INITIAL_KEYS)
        n = base.n_coords
        if n == 3:
            for k in ("x", "x_dot"):
                if k in t:
                    raise ScenarioError(
                        f"{self.source}: {key}.{k}: the base coordinate x exists only in base "
                        f"mode 'force', but this variant's base mode is {base.kind!r}"
                    )
        names = ("rho", "phi", "psi", "x")[:n]
        q0 = np.zeros(n)
        qd0 = np.zeros(n)
        cfg: dict[str, Any] = {}
        for i, c in enumerate(names):
            unit = math.pi / 180.0 if (self.deg and c in _ANGLE_COORDS) else 1.0
            q0[i] = self.number(f"{key}.{c}", t.get(c, 0.0)) * unit
            qd0[i] = self.number(f"{key}.{c}_dot", t.get(f"{c}_dot", 0.0)) * unit
            cfg[c] = float(q0[i])
            cfg[f"{c}_dot"] = float(qd0[i])
        return q0, qd0, cfg

    # -- time and solver -----------------------------------------------------------------------
    def time(self, key: str, t: dict[str, Any]) -> tuple[NDArray[np.float64], dict[str, Any]]:
        self.check_keys(key, t, _TIME_KEYS)
        if "t_end" not in t:
            raise ScenarioError(
                f"{self.source}: {key}.t_end: missing; expected the end time of "
                "the run in s (e.g. [time] t_end = 5.0)"
            )
        t0 = self.number(f"{key}.t_start", t.get("t_start", 0.0))
        t1 = self.number(f"{key}.t_end", t["t_end"])
        if not t1 > t0:
            raise self.fail(f"{key}.t_end", f"a time greater than t_start = {t0:g} s", t["t_end"])
        if "n_out" in t and "dt" in t:
            raise ScenarioError(f"{self.source}: {key}: give n_out or dt, not both")
        if "dt" in t:
            dt = self.number(f"{key}.dt", t["dt"], lo=0.0, lo_open=True)
            n = int(round((t1 - t0) / dt)) + 1
            if n < 2:
                raise self.fail(f"{key}.dt", f"a step smaller than the span {t1 - t0:g} s", dt)
        else:
            n = self.integer(f"{key}.n_out", t.get("n_out", _DEFAULT_N_OUT), lo=2)
        if n > 2_000_001:
            raise self.fail(f"{key}.n_out", "at most 2000001 output points", n)
        return np.linspace(t0, t1, n), {"t_start": t0, "t_end": t1, "n_out": n}

    def solver(
        self, key: str, t: dict[str, Any], t_eval: NDArray[np.float64]
    ) -> dict[str, float | int]:
        self.check_keys(key, t, _SOLVER_KEYS)
        out: dict[str, float | int] = {}
        if "rtol" in t:
            out["rtol"] = self.number(f"{key}.rtol", t["rtol"], lo=0.0, lo_open=True, hi=1.0)
        if "atol" in t:
            out["atol"] = self.number(f"{key}.atol", t["atol"], lo=0.0, lo_open=True)
        for k in ("first_step", "max_step"):
            if k in t:
                out[k] = self.number(f"{key}.{k}", t[k], lo=0.0, lo_open=True)
        if "max_steps" in t:
            out["max_steps"] = self.integer(f"{key}.max_steps", t["max_steps"], lo=1)
        return out

    # -- output --------------------------------------------------------------------------------
    def output(self, v: object, variants: list[Variant]) -> OutputSpec:
        t = self.table("output", v)
        self.check_keys("output", t, _OUTPUT_KEYS)
        plots = t.get("plots", list(OutputSpec.plots))
        if not isinstance(plots, list):
            raise self.fail("output.plots", "an array of figure names", plots)
        for i, p in enumerate(plots):
            self.string(f"output.plots[{i}]", p, PLOT_KINDS)
        labels = [v.label for v in variants]
        anim = t.get("animate", False)
        animate: str | None
        if isinstance(anim, bool):
            animate = labels[0] if anim else None
        elif isinstance(anim, str) and anim in labels:
            animate = anim
        else:
            raise self.fail(
                "output.animate",
                f"true, false or a variant label (one of {', '.join(map(repr, labels))})",
                anim,
            )
        if animate is not None and next(v for v in variants if v.label == animate).expect != "ok":
            raise self.fail("output.animate", "a variant that is expected to run", anim)
        stills: list[float] = []
        if t.get("stills"):
            if animate is None:
                raise ScenarioError(
                    f"{self.source}: output.stills: still frames are drawn from "
                    "the animated variant; set output.animate too"
                )
            if not isinstance(t["stills"], list):
                raise self.fail("output.stills", "an array of times (s)", t["stills"])
            var = next(v for v in variants if v.label == animate)
            lo, hi = var.t_span
            for i, s in enumerate(t["stills"]):
                x = self.number(f"output.stills[{i}]", s)
                if not lo <= x <= hi:
                    raise self.fail(f"output.stills[{i}]", f"a time within [{lo:g}, {hi:g}] s", s)
                stills.append(x)
        frames = self.integer("output.frames", t.get("frames", _DEFAULT_FRAMES), lo=2)
        osc = self.boolean("output.oscillation", t.get("oscillation", False))
        csv = self.boolean("output.csv", t.get("csv", True))
        return OutputSpec(tuple(plots), animate, tuple(stills), frames, osc, csv)


# -- running -----------------------------------------------------------------------------------
@dataclass(eq=False)
class VariantRun:
    """The outcome of one variant: a result, or the error it raised.

    Attributes
    ----------
    variant : Variant
    result : object or None
        The :func:`gimbal_rs.simulate` result (None when the run raised).
    error : GimbalError or None
        The error raised (expected when ``variant.expect == "singular"``).
    wall_time : float
        Seconds spent in ``simulate``.
    """

    variant: Variant
    result: Any = None
    error: GimbalError | None = None
    wall_time: float = 0.0

    @property
    def ok(self) -> bool:
        """True when the outcome is the expected one."""
        if self.variant.expect == "singular":
            return isinstance(self.error, SingularMassMatrixError)
        return self.error is None and self.result is not None and bool(self.result.success)

    def problem(self) -> str:
        """Why the outcome is not the expected one ('' when it is)."""
        if self.ok:
            return ""
        v = self.variant
        if v.expect == "singular":
            if self.error is None:
                return (
                    f"variant {v.label!r} was expected to raise SingularMassMatrixError but it ran"
                )
            return f"variant {v.label!r} raised {type(self.error).__name__}: {self.error}"
        if self.error is not None:
            return f"variant {v.label!r} failed: {type(self.error).__name__}: {self.error}"
        msg = getattr(self.result, "message", "")
        return f"variant {v.label!r}: the integrator failed: {msg}"


@dataclass(eq=False)
class ScenarioRun:
    """All variant runs of one scenario."""

    scenario: Scenario
    runs: list[VariantRun] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.runs)

    def completed(self) -> list[VariantRun]:
        """The runs that produced a result."""
        return [r for r in self.runs if r.result is not None]


def run_variant(variant: Variant) -> VariantRun:
    """Run one variant through :func:`gimbal_rs.simulate`; a GimbalError is caught and kept."""
    from . import simulate

    t0 = time.perf_counter()
    try:
        res = simulate(
            variant.params,
            variant.q0,
            variant.qd0,
            variant.t_span,
            base=variant.base,
            t_eval=variant.t_eval,
            **variant.solver,  # type: ignore[arg-type]
        )
    except GimbalError as e:
        return VariantRun(variant, None, e, time.perf_counter() - t0)
    return VariantRun(variant, res, None, time.perf_counter() - t0)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_scenario(
    scenario: Scenario, progress: Callable[[str], None] | None = _stderr
) -> ScenarioRun:
    """Run every variant of ``scenario``, reporting one line per variant to ``progress``."""
    out = ScenarioRun(scenario)
    n = len(scenario.variants)
    for i, v in enumerate(scenario.variants, 1):
        r = run_variant(v)
        out.runs.append(r)
        if progress is not None:
            head = f"[{scenario.name} {i}/{n}] {v.label}:"
            if r.result is not None:
                res = r.result
                tail = (
                    f"t = {res.t[0]:g}..{res.t[-1]:g} s, {res.n_accepted} steps "
                    f"({res.n_rejected} rejected), {res.nfev} evaluations, "
                    f"{r.wall_time * 1e3:.0f} ms"
                )
                if not r.ok:
                    tail += f"  FAILED: {r.problem()}"
            elif r.ok:
                tail = f"singular as expected ({type(r.error).__name__})"
            else:
                tail = f"FAILED: {r.problem()}"
            progress(f"{head} {tail}")
    return out


def _slug(label: str) -> str:
    """A file-name stem from a variant label (letters, digits, '-' and '_' only)."""
    s = re.sub(r"[^A-Za-z0-9-]+", "_", label).strip("_")
    return s or "variant"


def write_study(
    runs: Sequence[ScenarioRun],
    out_dir: str | os.PathLike[str],
    *,
    animate: bool = True,
    progress: Callable[[str], None] | None = _stderr,
    started: float | None = None,
) -> list[Path]:
    """Write figures, animation, data, resolved configs and ``summary.md`` of ``runs`` into the
    existing, empty folder ``out_dir`` (one sub-folder per scenario); ``started`` is the
    ``time.perf_counter()`` at which the study began (for the summary).

    Returns the files written."""
    from . import plot, summary

    out = Path(out_dir)
    written: list[Path] = []
    for sr in runs:
        sc = sr.scenario
        d = out / sc.name
        (d / "data").mkdir(parents=True)
        cfg = d / "config.toml"
        cfg.write_text(to_toml(sc.resolved()), "utf-8")
        written.append(cfg)
        used: set[str] = set()
        done = sr.completed()
        for r in done:
            slug = _slug(r.variant.label)
            while slug in used:
                slug += "_"
            used.add(slug)
            written += summary.write_data(
                r.result, d / "data" / slug, csv=sc.output.csv, label=r.variant.label
            )
        named = [(r.variant.label, r.result) for r in done]
        for kind in sc.output.plots if named else ():
            fig = plot.figure(kind, named, title=sc.title)
            if fig is None:
                continue
            p = d / f"{kind}.png"
            fig.savefig(p, dpi=110)
            written.append(p)
        if animate and sc.output.animate is not None:
            r = next(r for r in done if r.variant.label == sc.output.animate)
            t0 = time.perf_counter()
            paths = plot.animate(
                r.result,
                d / "animation.gif",
                frames=sc.output.frames,
                title=f"{sc.name}: {r.variant.label}",
            )
            written += paths
            if sc.output.stills:
                p = d / "stills.png"
                plot.stills(
                    r.result, sc.output.stills, title=f"{sc.name}: {r.variant.label}"
                ).savefig(p, dpi=100)
                written.append(p)
            if progress is not None:
                progress(
                    f"[{sc.name}] animation of {r.variant.label!r}: "
                    f"{sc.output.frames} frames, {time.perf_counter() - t0:.1f} s"
                )
    p = out / "summary.md"
    total = None if started is None else time.perf_counter() - started
    p.write_text(summary.markdown(runs, total_time=total), "utf-8")
    written.append(p)
    return written


_MARKER = ".gimbal-rs-out"


def run_study(
    scenarios: Iterable[Scenario],
    out_dir: str | os.PathLike[str],
    *,
    animate: bool = True,
    overwrite: bool = True,
    progress: Callable[[str], None] | None = _stderr,
) -> list[ScenarioRun]:
    """Run ``scenarios`` and write their study folder ``out_dir`` atomically.

    Everything is written into a temporary folder beside ``out_dir`` and renamed into place only
    when every variant gave its expected outcome and every file was written; a failure leaves no
    half-finished folder (an existing study folder from an earlier run is replaced only on
    success).

    Parameters
    ----------
    scenarios : iterable of Scenario
        Validated scenarios (see :func:`load`); their names must be distinct.
    out_dir : path
        The output folder.
    animate : bool
        Write the animations and stills the scenarios ask for.
    overwrite : bool
        Replace an existing gimbal-rs output folder; a non-empty folder that is not one is never
        replaced.
    progress : callable or None
        Receives one line per variant (default: stderr).

    Raises
    ------
    GimbalError
        A variant failed (the message names scenario and variant) or the folder is not
        replaceable. ScenarioError for duplicate scenario names.
    """
    scenarios = list(scenarios)
    names = [s.name for s in scenarios]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ScenarioError(f"two scenarios share the name {dup[0]!r}; their folders would clash")
    out = Path(out_dir).absolute()
    if out.exists():
        if not out.is_dir():
            raise GimbalError(f"{out}: exists and is not a folder")
        ours = (out / _MARKER).exists()
        if any(out.iterdir()) and not ours:
            raise GimbalError(
                f"{out}: exists, is not empty and is not a gimbal-rs output folder; "
                "choose another --out"
            )
        if ours and not overwrite:
            raise GimbalError(f"{out}: exists; pass overwrite (--force) to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        runs = []
        for s in scenarios:
            sr = run_scenario(s, progress)
            runs.append(sr)
            if not sr.ok:
                bad = next(r for r in sr.runs if not r.ok)
                raise GimbalError(f"scenario {s.name!r} ({s.source}): {bad.problem()}")
        write_study(runs, tmp, animate=animate, progress=progress, started=t_start)
        (tmp / _MARKER).write_text("written by gimbal-rs run\n", "utf-8")
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.rename(out, old / "x")
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return runs


# -- a small TOML writer for the resolved config -----------------------------------------------
def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_str(k)


def _toml_str(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    return f'"{out}"'


def _toml_value(v: object) -> str:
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
        return _toml_str(v)
    if isinstance(v, np.ndarray):
        return _toml_value(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def to_toml(doc: Mapping[str, Any]) -> str:
    """Serialise a document of tables, arrays of tables and plain values as TOML (enough for
    :meth:`Scenario.resolved`; sub-tables become ``[a.b]`` headers, deeper tables inline)."""
    lines: list[str] = []

    def emit_table(prefix: str, t: Mapping[str, Any], header: str) -> None:
        plain = {k: v for k, v in t.items() if not _is_section(v)}
        subs = {k: v for k, v in t.items() if _is_section(v)}
        if header:
            lines.append("")
            lines.append(header)
        for k, v in plain.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subs.items():
            name = f"{prefix}{_toml_key(k)}"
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
