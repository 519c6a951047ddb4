"""Monte Carlo study files (TOML) and the ``gimbal-rs montecarlo CONFIG --n N --out DIR`` command.

A study file names a seed, a sample count, the hand motion, the initial state, the time span, and
one or more designs (``[[design]]``: a label, parameters, and parameters to vary). Every design
runs with the same seed, so sample i of each design sees the same hand motion. Shipped studies
live in ``gimbal_rs/scenarios/montecarlo/`` (``gimbal-rs montecarlo mc_balanced_vs_unbalanced``).

Keys (all optional except ``[[design]]``)::

    seed = 1                      n = 1000                  title = "..."
    [time]       t_end = 5.0      stats_at = "steps"        # or "t_eval" with n_out = 501
    [solver]     rtol = 1e-6      atol = 1e-9               max_steps = 1000000
                 method = "RK45"  # or "DOP853" (as in scenario files; the same steps as simulate)
    [disturbance]
    preset = "default"            # default | standing | none
    scale = 1.0                   # every component's amplitude times this
    recorded = "motion.csv"       # t, px, py, pz, roll, pitch, yaw (angle_unit = "deg"|"rad")
    [disturbance.tremor]          # override a component's keys, or define a new one:
    band = [6.0, 12.0]            # kind = "band"|"harmonics"|"constant", terms, channels,
    amplitude = {dist = "triangular", low = 0.0147, mode = 0.0981, high = 0.343}
                                  # quantity = "displacement"|"acceleration", fundamental,
                                  # harmonics = [[1, 1.0], [2, 0.25]], enabled = false
    [initial]    mode = "equilibrium"   guess = [0, 0, 0]   q = {phi = {dist = "normal", ...}}
    [vary]       mc = {dist = "normal", mean = 0.8, sd = 0.04}       # for every design
                 "controller.kp" = {dist = "uniform", low = 1.5, high = 2.5} # motor/controller
                                  # numbers too: gimbal_rs.control.CONTROL_VARY_NAMES
    [motors]     torque_limit = 0.5   kt = 0.08   resistance = 6.0   # as in scenario files
    [controller] kind = "attitude"    target = "follow"   kp = 2.0   kd = 0.15   rate = 1000
    [[joint_stops]]  joint = "psi"   lower = -0.5   upper = 0.5   restitution = 0.5   # rad
    [[events]]   kind = "camera_deviation"   value = 0.3   terminal = true   # every sample's:
                 # kind coordinate|rate (with name = "rho"...), lock_index, camera_deviation
                 # (value: the angle, rad), joint_stop (with stop = 0); direction = -1|0|1
    [[design]]
    label = "balanced"
    params = {preset = "balanced", damping = 0.002}   # preset default|balanced + overrides
    vary = {"camera_offset[0]" = {dist = "uniform", low = -0.003, high = 0.003}}
    motors = {enabled = false}   controller = {kind = "none"}   # a design's own (here: off)
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import math
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import events
from . import montecarlo as mc
from .control import Controller, Motor, control_index, is_control_name, study_control_spec
from .control import config as control_config
from .errors import GimbalError, InvalidParameterError, MissingDependencyError
from .montecarlo.results import _jsonable
from .montecarlo.study import check_control_span
from .params import GimbalParams
from .simulate import DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL, METHODS
from .studies import catalog, sections
from .studies.folder import atomic_folder, hold_signals, make_temp_dir
from .studies.schema import ScenarioError, Validator, is_number, parse

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import TypeVar

    _T = TypeVar("_T")

__all__ = [
    "StudyConfig",
    "Design",
    "loads",
    "load_config",
    "run_config",
    "add_parser",
    "builtin_names",
    "table_format",
    "save_table",
    "TABLE_FORMATS",
    "MC_EXTRA",
]

_TOP = (
    "name",
    "title",
    "description",
    "seed",
    "n",
    "damping",
    "time",
    "solver",
    "disturbance",
    "initial",
    "vary",
    "motors",
    "controller",
    "joint_stops",
    "events",
    "design",
)
_TIME = ("t_end", "stats_at", "n_out")
_SOLVER = ("rtol", "atol", "max_step", "max_steps", "method")
_DISTURBANCE = ("preset", "scale", "recorded", "angle_unit")
_COMPONENT_KEYS = (
    "channels",
    "amplitude",
    "kind",
    "band",
    "terms",
    "fundamental",
    "harmonics",
    "quantity",
    "enabled",
)
_INITIAL = ("mode", "guess", "q", "qd")
_STOP = ("joint", "lower", "upper", "restitution")
#: The built-in events a study file names, with the keys each takes beyond ``kind``.
_EVENTS: dict[str, tuple[Callable[..., events.Event], tuple[str, ...]]] = {
    "coordinate": (events.coordinate, ("name", "value")),
    "rate": (events.rate, ("name", "value")),
    "lock_index": (events.lock_index, ("value",)),
    "camera_deviation": (events.camera_deviation, ("value",)),
    "joint_stop": (events.joint_stop, ("stop",)),
}
_DESIGN = ("label", "params", "vary", "motors", "controller")
_PRESETS = {
    "default": mc.DisturbanceModel.default,
    "standing": mc.DisturbanceModel.standing,
    "none": mc.DisturbanceModel.none,
}
_MARKER_TEXT = "written by gimbal-rs montecarlo\n"
#: How to install the optional packages of Monte Carlo at scale (pyarrow, pandas, Dask, tqdm).
MC_EXTRA = 'pip install "gimbal_rs[mc]"'
#: The table formats a study's results are written in, and the package each needs beyond the
#: default install (None: numpy alone).
TABLE_FORMATS: dict[str, str | None] = {"parquet": "pyarrow", "csv": None, "npz": None}
#: The entry of an ``.npz`` table holding the study's metadata (JSON).
NPZ_META = "__meta__"
#: The motors' statistics a study with motors adds to its summary.
_MOTOR_STATS = [f"{k}_{j}" for k in ("torque_rms", "torque_peak", "saturated_time")
                for j in ("rho", "phi", "psi")] + ["power_mean", "power_peak",
                "attitude_error_rms", "attitude_error_p95", "attitude_error_max"]  # fmt: skip


@dataclass(frozen=True)
class Design:
    """One design of a study: a label, its nominal parameters and what varies per sample."""

    label: str
    params: GimbalParams
    vary: dict[str, mc.Distribution] = field(default_factory=dict)
    #: Motors (three, None per joint without one; None: motors off) and controller, as
    #: ``monte_carlo`` takes them.
    motors: tuple[Motor | None, ...] | None = None
    controller: Controller | None = None


@dataclass(frozen=True)
class StudyConfig:
    """A validated Monte Carlo study file: every design runs with the same seed and options."""

    name: str
    title: str
    description: str
    seed: int
    n: int
    designs: tuple[Design, ...]
    disturbance: mc.DisturbanceModel
    initial: mc.Initial
    options: dict[str, Any]
    source: str = "<string>"


def builtin_names() -> list[str]:
    """The shipped Monte Carlo studies (``gimbal_rs/scenarios/montecarlo/*.toml``)."""
    return catalog.builtin_names(catalog.MONTECARLO)


class _Loader(Validator):
    """Validates one study document (the shared validator; mc's own checks are wrapped so that
    their messages name the file and key too)."""

    def __init__(self, source: str, base_dir: Path) -> None:
        super().__init__(source)
        self.base_dir = base_dir

    def wrapped(self, key: str, fn: Callable[..., _T], *args: Any, **kw: Any) -> _T:
        try:
            return fn(*args, **kw)
        except ScenarioError:
            raise
        except (InvalidParameterError, TypeError, ValueError) as e:
            raise self.error(key, str(e)) from None

    def study(self, doc: dict[str, Any], default_name: str) -> StudyConfig:
        if "variant" in doc and "design" not in doc:
            raise self.error(
                "variant", "this is a scenario file ([[variant]]): run it with gimbal-rs run"
            )
        self.check_keys("", doc, _TOP)
        name = self.string("name", doc.get("name", default_name))
        title = self.string("title", doc.get("title", ""))
        description = self.string("description", doc.get("description", "")).strip()
        seed = self.integer("seed", doc.get("seed", 0), lo=0, hi=2**64 - 1)
        n = self.integer("n", doc.get("n", 1000), lo=0)
        options = self.options(doc)
        dist = self.disturbance(self.table("disturbance", doc.get("disturbance", {})))
        initial = self.initial(self.table("initial", doc.get("initial", {})))
        common = self.vary("vary", doc.get("vary", {}))
        motors, controller = self.control("", doc)
        raw = doc.get("design")
        if raw is None:
            raise self.missing("design", "at least one [[design]] table (label, params, vary)")
        if not isinstance(raw, list) or not raw:
            raise self.fail("design", "an array of tables ([[design]]), at least one", raw)
        designs = []
        for k, d in enumerate(raw):
            key = f"design[{k}]"
            d = self.table(key, d)
            self.check_keys(key, d, _DESIGN)
            label = self.string(f"{key}.label", d.get("label", f"design {k}"))
            params, _ = sections.params(
                self, f"{key}.params", self.table(f"{key}.params", d.get("params", {}))
            )
            vary = {**common, **self.vary(f"{key}.vary", d.get("vary", {}))}
            # A design's own [motors]/[controller] table replaces the study's.
            m, c = self.control(f"{key}.", d)
            m = motors if "motors" not in d else m
            c = controller if "controller" not in d else c
            self.wrapped(key, study_control_spec, m, c,
                         {k: x.spec() for k, x in vary.items() if is_control_name(k)})  # fmt: skip
            self.wrapped(f"{key}.controller" if "controller" in d else "controller",
                         check_control_span, params, m, c, options["t_end"],
                         vary.get("controller.rate"))  # fmt: skip
            designs.append(Design(label, params, vary, m, c))
        labels = [d.label for d in designs]
        if len(set(labels)) != len(labels):
            raise self.fail("design", "designs with unique labels", labels)
        return StudyConfig(
            name=name,
            title=title,
            description=description,
            seed=seed,
            n=n,
            designs=tuple(designs),
            disturbance=dist,
            initial=initial,
            options=options,
            source=self.source,
        )

    def options(self, doc: dict[str, Any]) -> dict[str, Any]:
        tm = self.table("time", doc.get("time", {}))
        self.check_keys("time", tm, _TIME)
        sv = self.table("solver", doc.get("solver", {}))
        self.check_keys("solver", sv, _SOLVER)
        t_end = self.number("time.t_end", tm.get("t_end", 5.0), lo=0.0, lo_open=True)
        stats_at = self.string("time.stats_at", tm.get("stats_at", "steps"), ("steps", "t_eval"))
        max_step = sv.get("max_step", math.inf)
        options: dict[str, Any] = {
            "t_end": t_end,
            "stats_at": stats_at,
            # Numbers here, their ranges by the one rule (Validator.solver_rule, below).
            "rtol": self.number("solver.rtol", sv.get("rtol", DEFAULT_RTOL)),
            "atol": self.number("solver.atol", sv.get("atol", DEFAULT_ATOL)),
            "max_step": max_step
            if max_step == math.inf
            else self.number("solver.max_step", max_step),
            "max_steps": self.integer(
                "solver.max_steps", sv.get("max_steps", DEFAULT_MAX_STEPS), lo=-(2**63)
            ),
        }
        self.solver_rule("solver", options)
        if "method" in sv:
            options["method"] = self.string("solver.method", sv["method"], METHODS)
        if stats_at == "t_eval":
            k = self.integer("time.n_out", tm.get("n_out", 501), lo=2, hi=2_000_001)
            options["t_eval"] = [t_end * i / (k - 1) for i in range(k)]
        elif "n_out" in tm:
            raise self.error("time.n_out", 'output times are used only with stats_at = "t_eval"')
        if "damping" in doc:
            options["damping"] = self.damping(doc["damping"])
        if "joint_stops" in doc:
            options["joint_stops"] = [
                self.stop(f"joint_stops[{k}]", t)
                for k, t in enumerate(self.tables("joint_stops", doc["joint_stops"]))
            ]
        if "events" in doc:
            options["events"] = [
                self.event(f"events[{k}]", t)
                for k, t in enumerate(self.tables("events", doc["events"]))
            ]
        return options

    def tables(self, key: str, v: object) -> list[dict[str, Any]]:
        if not isinstance(v, list):
            raise self.fail(key, f"an array of tables ([[{key}]])", v)
        return [self.table(f"{key}[{k}]", t) for k, t in enumerate(v)]

    def stop(self, key: str, t: dict[str, Any]) -> events.JointStop:
        """A ``[[joint_stops]]`` table: ``gimbal_rs.events.JointStop``'s arguments (rad)."""
        self.check_keys(key, t, _STOP)
        return self.wrapped(key, events.JointStop, **t)

    def event(self, key: str, t: dict[str, Any]) -> events.Event:
        """An ``[[events]]`` table: a built-in event of ``gimbal_rs.events`` by ``kind``."""
        if "kind" not in t:
            raise self.missing(f"{key}.kind", f"one of {', '.join(_EVENTS)}")
        kind = self.string(f"{key}.kind", t["kind"], tuple(_EVENTS))
        build, args = _EVENTS[kind]
        self.check_keys(key, t, ("kind", *args, "terminal", "direction"))
        missing = [a for a in args if a not in t]
        if missing:
            raise self.missing(f"{key}.{missing[0]}", f"the {kind} event's {missing[0]}")
        kw = {k: t[k] for k in ("terminal", "direction") if k in t}
        return self.wrapped(key, build, *(t[a] for a in args), **kw)

    def damping(self, d: object) -> object:
        """``"unpowered"`` (the default), ``"params"`` (each design's own), or N m s/rad."""
        if d == "params":
            return None
        if d == "unpowered":
            return d
        vals = self.vector("damping", [d] if is_number(d) else d, None)
        if len(vals) not in (1, 3) or min(vals) < 0:
            raise self.fail(
                "damping",
                "'unpowered', 'params' (each design's own), or 1 or 3 coefficients >= 0 "
                "(N m s/rad)",
                d,
            )
        return vals[0] if len(vals) == 1 else vals

    def disturbance(self, t: dict[str, Any]) -> mc.DisturbanceModel:
        preset = self.string("disturbance.preset", t.get("preset", "default"), tuple(_PRESETS))
        model = _PRESETS[preset]()
        for name, v in t.items():
            if name in _DISTURBANCE:
                continue
            key = f"disturbance.{name}"
            ct = self.table(key, v)
            self.check_keys(key, ct, _COMPONENT_KEYS)
            if self.boolean(f"{key}.enabled", ct.get("enabled", True)) is False:
                if name in {c.name for c in model.components}:
                    model = model.without(name)
                continue
            kw = {k: x for k, x in ct.items() if k != "enabled"}
            for k in ("band", "harmonics", "channels"):
                if k in kw and isinstance(kw[k], list):
                    kw[k] = tuple(tuple(x) if isinstance(x, list) else x for x in kw[k])
            if "amplitude" in kw:
                kw["amplitude"] = self.wrapped(
                    f"{key}.amplitude", mc.as_distribution, kw["amplitude"], f"{key}.amplitude"
                )
            existing = {c.name: c for c in model.components}.get(name)
            if existing is not None:
                comp = self.wrapped(key, replace, existing, **kw)
            else:
                missing = [k for k in ("channels", "amplitude") if k not in kw]
                if missing:
                    known = ", ".join(c.name for c in model.components) or "none"
                    raise self.error(
                        key,
                        f"a new component needs {', '.join(missing)} (the components of preset "
                        f"{preset!r}: {known})",
                    )
                comp = self.wrapped(key, mc.Component, name=name, **kw)
            model = model.with_component(comp)
        scale = self.number("disturbance.scale", t.get("scale", 1.0), lo=0.0)
        if scale != 1.0:
            model = model.scaled(scale)
        if "recorded" in t:
            path = Path(self.string("disturbance.recorded", t["recorded"]))
            path = path if path.is_absolute() else self.base_dir / path
            unit = self.string("disturbance.angle_unit", t.get("angle_unit", "rad"), ("rad", "deg"))
            cols = sections.csv_columns(self, "disturbance.recorded", path, ("t", *mc.CHANNELS))
            rec = self.wrapped("disturbance.recorded", mc.recorded_motion, np.column_stack(cols),
                               angle_unit=unit)  # fmt: skip
            model = replace(model, recorded=rec)
        elif "angle_unit" in t:
            raise self.error(
                "disturbance.angle_unit", "the unit of a recorded table: give recorded too"
            )
        return model

    def initial(self, t: dict[str, Any]) -> mc.Initial:
        self.check_keys("initial", t, _INITIAL)
        mode = self.string("initial.mode", t.get("mode", "equilibrium"), ("equilibrium", "given"))
        guess = self.vector("initial.guess", t.get("guess", [0.0, 0.0, 0.0]), 3)
        return self.wrapped(
            "initial",
            mc.Initial,
            mode=mode,
            guess=tuple(guess),
            q=t.get("q", (0.0, 0.0, 0.0)),
            qd=t.get("qd", (0.0, 0.0, 0.0)),
        )

    def control(
        self, prefix: str, t: dict[str, Any]
    ) -> tuple[tuple[Motor | None, ...] | None, Controller | None]:
        """The ``motors`` and ``controller`` tables of ``t`` (gimbal_rs.control.config, as in
        scenario files; angles in rad)."""
        ms, _ = control_config.motors(self, f"{prefix}motors", self.table(
            f"{prefix}motors", t.get("motors", {})))  # fmt: skip
        c, _ = control_config.controller(self, f"{prefix}controller", self.table(
            f"{prefix}controller", t.get("controller", {})))  # fmt: skip
        return (None if ms is None else tuple(ms)), c

    def vary(self, key: str, t: object) -> dict[str, mc.Distribution]:
        out = {}
        for name, spec in self.table(key, t).items():
            if is_control_name(name):
                self.wrapped(f"{key}.{name}", control_index, name)
            else:
                self.wrapped(f"{key}.{name}", mc.param_index, name)
            out[name] = self.wrapped(f"{key}.{name}", mc.as_distribution, spec, f"{key}.{name}")
        return out


def loads(
    text: str,
    source: str = "<string>",
    base_dir: Path | None = None,
    *,
    default_name: str | None = None,
) -> StudyConfig:
    """Parse and validate a study file's text; ``source`` names it in errors, ``base_dir`` is
    where a relative ``recorded`` CSV path starts (default: the current folder), and
    ``default_name`` names a study whose file has no ``name`` (default: from ``source``)."""
    doc = parse(text, source)
    name = Path(source).stem if default_name is None else default_name
    return _Loader(source, base_dir or Path.cwd()).study(doc, name)


def load_config(path_or_name: str | Path) -> StudyConfig:
    """A study from a TOML file, or a shipped study by name (see :func:`builtin_names`)."""
    c = catalog.find(path_or_name, catalog.MONTECARLO)
    return loads(c.text, source=c.source, base_dir=c.base_dir, default_name=c.name)


def run_config(
    cfg: StudyConfig,
    *,
    n: int | None = None,
    out: str | Path | None = None,
    client: Any = None,
    threads: int | None = None,
    progress: bool = False,
    tables: str | None = None,
    force: bool = False,
) -> dict[str, mc.MonteCarloResult]:
    """Run every design of a study; with ``out``, write one table per design
    (``<label>.parquet``, ``.csv`` or ``.npz``: ``tables``, see :func:`table_format`),
    ``comparison.png`` and ``summary.md`` into that folder, atomically: the folder appears only
    when everything was written (after Ctrl-C, with the samples done so far, and
    MonteCarloInterrupted is raised again), never on an error; an earlier output folder of
    the same study is replaced (another study's only with ``force``), any other non-empty
    folder refused. Once the samples are finished, Ctrl-C or SIGTERM waits until they are
    written; if writing fails, they are saved as ``.npz`` files in a folder beside ``out`` (or
    in the temporary folder) that the error names. Returns {label: result}."""
    fmt = table_format(tables)  # a missing package is refused before any work
    kw = dict(n=n, client=client, threads=threads, progress=progress)
    results: dict[str, mc.MonteCarloResult] = {}
    if out is None:
        stopped: BaseException | None = _run(cfg, results, **kw)
    else:
        try:
            with atomic_folder(out, overwrite=True, marker_text=_MARKER_TEXT,
                               studies=[cfg.name], force=force) as tmp:  # fmt: skip
                try:
                    stopped = _run(cfg, results, **kw)
                    hold_signals()  # the samples are finished: writing them is not cut short
                except (KeyboardInterrupt, SystemExit) as e:
                    # The signal landed in Python (between or after the core's batches, where
                    # the core's polls cannot turn it into MonteCarloInterrupted): the designs
                    # finished so far are kept. The first signal makes the rest critical.
                    if not results:
                        raise
                    stopped = e
                _write(cfg, results, tmp, fmt)
        except GimbalError as e:
            if not results:
                raise
            raise GimbalError(f"{e}; {_rescue(results, Path(out))}") from None
    if stopped is not None:
        raise stopped
    return results


def table_format(tables: str | None = None) -> str:
    """The table format to write: ``tables`` (one of :data:`TABLE_FORMATS`), refused up front
    with a GimbalError if the package it needs is not installed; by default Parquet where
    pyarrow is installed, else CSV (numpy alone, the default install)."""
    if tables is None:
        return "parquet" if _installed(TABLE_FORMATS["parquet"]) else "csv"
    if tables not in TABLE_FORMATS:
        raise InvalidParameterError(
            f"tables = {tables!r}: expected one of {', '.join(TABLE_FORMATS)}"
        )
    need = TABLE_FORMATS[tables]
    if need is not None and not _installed(need):
        light = [f for f, p in TABLE_FORMATS.items() if p is None]
        raise MissingDependencyError(
            f"{tables} tables need {need}, which is not installed: {MC_EXTRA}, or write "
            f"{' or '.join(light)} tables (--format {'|'.join(light)}), which need numpy alone"
        )
    return tables


def _installed(module: str | None) -> bool:
    return module is None or importlib.util.find_spec(module) is not None


def save_table(r: mc.MonteCarloResult, stem: Path, fmt: str) -> list[Path]:
    """Write ``r``'s table to ``stem`` + ``.parquet``, ``.csv`` or ``.npz`` (``fmt``); a CSV
    table has its metadata (seed, parameters, versions) beside it in ``stem.json``, the others
    inside. Returns the files written."""
    meta = {**r.meta, "interrupted": r.interrupted}
    if fmt == "parquet":
        return [r.save_parquet(stem.with_suffix(".parquet"))]
    if fmt == "npz":
        p = stem.with_suffix(".npz")
        cols: dict[str, Any] = {k: v.astype(str) if v.dtype.kind == "O" else v
                                for k, v in r.table.items()}  # fmt: skip
        cols[NPZ_META] = np.array(json.dumps(meta, default=_jsonable))
        np.savez(p, **cols)
        return [p]
    p, j = stem.with_suffix(".csv"), stem.with_suffix(".json")
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(r.table)
        w.writerows(zip(*(v.tolist() for v in r.table.values()), strict=True))
    j.write_text(json.dumps(meta, default=_jsonable, indent=1) + "\n", "utf-8")
    return [p, j]


def _rescue(results: dict[str, mc.MonteCarloResult], out: Path) -> str:
    """Save finished samples as ``.npz`` files (numpy alone) in a new folder beside ``out``, or
    in the temporary folder; says where (or that they could not be saved)."""
    done = sum(int(np.sum(r.table["status"] != mc.STATUS["not_run"])) for r in results.values())
    out = Path(out).absolute()
    for parent in (out.parent, Path(tempfile.gettempdir())):
        d = None
        try:
            d = make_temp_dir(f"{out.name}.samples-", parent)
            for label, r in results.items():
                save_table(r, d / _slug(label), "npz")
        except OSError:
            if d is not None:
                shutil.rmtree(d, ignore_errors=True)
            continue
        return (
            f"the {done} finished samples are saved in {d}/ (one .npz table per design: "
            "numpy.load reads it)"
        )
    return f"the {done} finished samples could not be saved anywhere either"


def _run(
    cfg: StudyConfig,
    results: dict[str, mc.MonteCarloResult],
    *,
    n: int | None,
    client: Any,
    threads: int | None,
    progress: bool,
) -> mc.MonteCarloInterrupted | None:
    """Run the designs in turn into ``results`` (kept by the caller if one of them raises)."""
    for d in cfg.designs:
        try:
            results[d.label] = mc.monte_carlo(
                d.params,
                cfg.n if n is None else n,
                seed=cfg.seed,
                disturbance=cfg.disturbance,
                vary=d.vary,
                initial=cfg.initial,
                client=client,
                threads=threads,
                progress=progress,
                label=d.label,
                motors=d.motors,
                controller=d.controller,
                **cfg.options,
            )
        except mc.MonteCarloInterrupted as e:
            results[d.label] = e.result
            return e
    return None


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def _write(
    cfg: StudyConfig, results: dict[str, mc.MonteCarloResult], outdir: Path, fmt: str
) -> None:
    from . import mcplot

    files = []
    for label, r in results.items():
        files += [p.name for p in save_table(r, outdir / _slug(label), fmt)]
    mcplot.plot_comparison(results, path=outdir / "comparison.png", title=cfg.title or cfg.name)
    lines = [
        f"# {cfg.title or cfg.name}",
        "",
        cfg.description,
        "",
        f"seed {cfg.seed}, {cfg.options['t_end']:g} s per sample",
        "",
    ]
    cols = [mc.METRICS[c] for c in mc.HEADLINE]
    lines.append(
        "| design | samples ok | "
        + " | ".join(f"{m.label} ({m.shown}) p5 / p50 / p95" for m in cols)
        + " |"
    )
    lines.append("|" + " --- |" * (2 + len(cols)))
    for label, r in results.items():
        # A design none of whose samples succeeded has no percentiles (NoSuccessError).
        cells = [" / ".join(f"{m.show(x):.4g}" for x in r.percentiles(m.name))
                 if r.ok.any() else "no sample succeeded" for m in cols]  # fmt: skip
        lines.append(f"| {label} | {int(r.ok.sum())}/{len(r)} | " + " | ".join(cells) + " |")
    shown = list(mc.HEADLINE)
    if any(d.motors is not None or d.controller is not None for d in cfg.designs):
        motor_cols = [mc.METRICS[c] for c in _MOTOR_STATS]
        lines += ["", "Motors (p50 / p95 over the samples):", ""]
        lines.append("| design | " + " | ".join(m.axis_label for m in motor_cols) + " |")
        lines.append("|" + " --- |" * (1 + len(motor_cols)))
        for label, r in results.items():
            cells = [" / ".join(f"{m.show(x):.3g}" for x in r.percentiles(m.name, (50, 95)))
                     if r.ok.any() else "no sample succeeded" for m in motor_cols]  # fmt: skip
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        shown += _MOTOR_STATS
    lines += ["", mc.metrics_markdown(shown), "", "Figure: comparison.png.", "",
              f"Tables ({fmt}, one row per sample): {', '.join(files)}."]  # fmt: skip
    (outdir / "summary.md").write_text("\n".join(lines) + "\n", "utf-8")


# -- command line --------------------------------------------------------------------------------
def add_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Add ``montecarlo`` to the ``gimbal-rs`` sub-commands."""
    p = subparsers.add_parser(
        "montecarlo",
        help="run a Monte Carlo study file (designs under random hand shake)",
        description="Run a Monte Carlo study (a TOML file or a shipped study: "
        f"{', '.join(builtin_names())}) and write one table per design, comparison.png and "
        "summary.md.",
    )
    p.add_argument("config", metavar="CONFIG", help="study file (.toml) or shipped study name")
    p.add_argument("--n", type=int, default=None, help="samples per design (default: the file's)")
    p.add_argument("-o", "--out", default="gimbal-rs-mc", metavar="DIR", help="output folder")
    p.add_argument("--seed", type=int, default=None, help="override the file's seed")
    p.add_argument("--threads", type=int, default=None, help="rayon threads (default: all)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a dask.distributed scheduler address to run the chunks on",
    )
    p.add_argument(
        "--format",
        choices=tuple(TABLE_FORMATS),
        default=None,
        help="the tables' format (default: parquet where pyarrow is installed, else csv; "
        "csv and npz need nothing beyond the default install)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an output folder holding another study's results",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd)
    return p


def _cmd(args: argparse.Namespace) -> int:
    table_format(args.format)  # what the run needs is checked before it starts
    if args.scheduler and not _installed("distributed"):
        raise MissingDependencyError(
            f"--scheduler needs dask.distributed, which is not installed: {MC_EXTRA}"
        )
    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = replace(cfg, seed=args.seed)
    client = None
    if args.scheduler:
        from distributed import Client

        try:
            client = Client(args.scheduler, timeout=30)
        except (OSError, TimeoutError) as e:
            raise GimbalError(f"--scheduler {args.scheduler}: cannot connect: {e}") from None
    t0 = time.perf_counter()
    try:
        res = run_config(
            cfg,
            n=args.n,
            out=args.out,
            client=client,
            threads=args.threads,
            progress=not args.quiet,
            tables=args.format,
            force=args.force,
        )
    except mc.MonteCarloInterrupted as e:
        print(f"gimbal-rs montecarlo: {e}; partial results in {args.out}/", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    if not args.quiet:
        total = sum(len(r) for r in res.values())
        print(
            f"wrote {args.out}/ ({len(res)} designs, {total} samples) in "
            f"{time.perf_counter() - t0:.1f} s",
            file=sys.stderr,
        )
    return 0
