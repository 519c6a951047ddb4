"""Monte Carlo study files (TOML) and the ``gimbal-rs montecarlo CONFIG --n N --out DIR`` command.

A study file names a seed, a sample count, the hand motion, the initial state, the time span, and
one or more designs (``[[design]]``: a label, parameters, and parameters to vary). Every design
runs with the same seed, so sample i of each design sees the same hand motion. Shipped studies
live in ``gimbal_rs/scenarios/montecarlo/`` (``gimbal-rs montecarlo mc_balanced_vs_unbalanced``).

Keys (all optional except ``[[design]]``)::

    seed = 1                      n = 1000                  title = "..."
    [time]       t_end = 5.0      stats_at = "steps"        # or "t_eval" with n_out = 501
    [solver]     rtol = 1e-6      atol = 1e-9               max_steps = 1000000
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
    [[design]]
    label = "balanced"
    params = {preset = "balanced", damping = 0.002}   # preset default|balanced + overrides
    vary = {"camera_offset[0]" = {dist = "uniform", low = -0.003, high = 0.003}}
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from . import montecarlo as mc
from .errors import InvalidParameterError
from .params import GimbalParams

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 only
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = ["StudyConfig", "Design", "load_config", "run_config", "add_parser", "builtin_names"]

_TOP = {
    "name",
    "title",
    "description",
    "seed",
    "n",
    "time",
    "solver",
    "disturbance",
    "initial",
    "vary",
    "design",
    "damping",
}
_SCALARS = ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0")
_COMPONENT_KEYS = {
    "channels",
    "amplitude",
    "kind",
    "band",
    "terms",
    "fundamental",
    "harmonics",
    "quantity",
    "enabled",
}


@dataclass(frozen=True)
class Design:
    label: str
    params: GimbalParams
    vary: dict[str, mc.Distribution] = field(default_factory=dict)


@dataclass(frozen=True)
class StudyConfig:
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
    root = resources.files("gimbal_rs") / "scenarios" / "montecarlo"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _fail(src: str, key: str, msg: str) -> InvalidParameterError:
    return InvalidParameterError(f"{src}: {key}: {msg}")


def _table(src: str, key: str, v: object) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise _fail(src, key, f"expected a table, got {v!r}")
    return v


def _keys(src: str, key: str, t: dict[str, Any], allowed: set[str]) -> None:
    extra = sorted(set(t) - allowed)
    if extra:
        raise _fail(src, key, f"unknown key(s) {extra}; expected some of {sorted(allowed)}")


def _params(src: str, key: str, t: dict[str, Any]) -> GimbalParams:
    _keys(src, key, t, {"preset", *_SCALARS, "camera_offset", "damping"})
    preset = t.get("preset", "default")
    if preset not in ("default", "balanced"):
        raise _fail(src, f"{key}.preset", f"{preset!r}: expected 'default' or 'balanced'")
    kw = {k: v for k, v in t.items() if k != "preset"}
    if "damping" in kw and isinstance(kw["damping"], (int, float)):
        kw["damping"] = [float(kw["damping"])] * 3
    try:
        return GimbalParams.balanced(**kw) if preset == "balanced" else GimbalParams(**kw)
    except (InvalidParameterError, TypeError, ValueError) as e:
        raise _fail(src, key, f"impossible parameters: {e}") from None


def _vary(src: str, key: str, t: object) -> dict[str, mc.Distribution]:
    out = {}
    for name, spec in _table(src, key, t).items():
        try:
            mc.param_index(name)
            out[name] = mc.as_distribution(spec, f"{key}.{name}")
        except InvalidParameterError as e:
            raise _fail(src, f"{key}.{name}", str(e)) from None
    return out


def _disturbance(src: str, t: dict[str, Any], base_dir: Path) -> mc.DisturbanceModel:
    preset = t.get("preset", "default")
    presets = {
        "default": mc.DisturbanceModel.default,
        "standing": mc.DisturbanceModel.standing,
        "none": mc.DisturbanceModel.none,
    }
    if preset not in presets:
        raise _fail(src, "disturbance.preset", f"{preset!r}: expected {', '.join(presets)}")
    model = presets[preset]()
    for name, v in t.items():
        if name in ("preset", "scale", "recorded", "angle_unit"):
            continue
        ct = _table(src, f"disturbance.{name}", v)
        _keys(src, f"disturbance.{name}", ct, _COMPONENT_KEYS)
        if ct.get("enabled", True) is False:
            if name in {c.name for c in model.components}:
                model = model.without(name)
            continue
        kw = {k: v for k, v in ct.items() if k != "enabled"}
        for k in ("band", "harmonics", "channels"):
            if k in kw and isinstance(kw[k], list):
                kw[k] = tuple(tuple(x) if isinstance(x, list) else x for x in kw[k])
        try:
            existing = {c.name: c for c in model.components}.get(name)
            if "amplitude" in kw:
                kw["amplitude"] = mc.as_distribution(
                    kw["amplitude"], f"disturbance.{name}.amplitude"
                )
            if existing is not None:
                comp = replace(existing, **kw)
            else:
                missing = [k for k in ("channels", "amplitude") if k not in kw]
                if missing:
                    raise InvalidParameterError(
                        f"a new component needs {missing} (known components: "
                        f"{', '.join(c.name for c in model.components) or 'none'})"
                    )
                comp = mc.Component(name=name, **kw)
        except (InvalidParameterError, TypeError) as e:
            raise _fail(src, f"disturbance.{name}", str(e)) from None
        model = model.with_component(comp)
    scale = t.get("scale", 1.0)
    if not isinstance(scale, (int, float)) or not scale >= 0:
        raise _fail(src, "disturbance.scale", f"{scale!r}: expected a number >= 0")
    if scale != 1.0:
        model = model.scaled(float(scale))
    if "recorded" in t:
        path = Path(t["recorded"])
        path = path if path.is_absolute() else base_dir / path
        rec = mc.recorded_motion(path, angle_unit=t.get("angle_unit", "rad"))
        model = replace(model, recorded=rec)
    return model


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> StudyConfig:
    """Parse a study file's text."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidParameterError(f"{source}: not valid TOML: {e}") from None
    src = source
    _keys(src, "top level", doc, _TOP)
    seed, n = doc.get("seed", 0), doc.get("n", 1000)
    if not isinstance(seed, int) or seed < 0:
        raise _fail(src, "seed", f"{seed!r}: expected an integer >= 0")
    if not isinstance(n, int) or n < 0:
        raise _fail(src, "n", f"{n!r}: expected an integer >= 0")
    tm = _table(src, "time", doc.get("time", {}))
    _keys(src, "time", tm, {"t_end", "stats_at", "n_out"})
    sv = _table(src, "solver", doc.get("solver", {}))
    _keys(src, "solver", sv, {"rtol", "atol", "max_step", "max_steps"})
    t_end = tm.get("t_end", 5.0)
    if not isinstance(t_end, (int, float)) or not 0 < t_end < math.inf:
        raise _fail(src, "time.t_end", f"{t_end!r}: expected a duration > 0 (s)")
    options: dict[str, Any] = {
        "t_end": float(t_end),
        "stats_at": tm.get("stats_at", "steps"),
        "rtol": sv.get("rtol", 1e-6),
        "atol": sv.get("atol", 1e-9),
        "max_step": sv.get("max_step", math.inf),
        "max_steps": sv.get("max_steps", 1_000_000),
    }
    if options["stats_at"] == "t_eval":
        k = int(tm.get("n_out", 501))
        options["t_eval"] = [t_end * i / (k - 1) for i in range(k)]
    elif options["stats_at"] != "steps":
        raise _fail(src, "time.stats_at", f"{options['stats_at']!r}: expected steps or t_eval")
    dist = _disturbance(
        src, _table(src, "disturbance", doc.get("disturbance", {})), base_dir or Path.cwd()
    )
    ini = _table(src, "initial", doc.get("initial", {}))
    _keys(src, "initial", ini, {"mode", "guess", "q", "qd"})
    try:
        q = ini.get("q", (0.0, 0.0, 0.0))
        qd = ini.get("qd", (0.0, 0.0, 0.0))
        initial = mc.Initial(
            mode=ini.get("mode", "equilibrium"),
            guess=tuple(ini.get("guess", (0.0, 0.0, 0.0))),
            q=q,
            qd=qd,
        )
    except (InvalidParameterError, TypeError) as e:
        raise _fail(src, "initial", str(e)) from None
    common = _vary(src, "vary", doc.get("vary", {}))
    raw_designs = doc.get("design")
    if not isinstance(raw_designs, list) or not raw_designs:
        raise _fail(src, "design", "give at least one [[design]] table (label, params, vary)")
    designs = []
    for k, d in enumerate(raw_designs):
        key = f"design[{k}]"
        d = _table(src, key, d)
        _keys(src, key, d, {"label", "params", "vary"})
        label = d.get("label", f"design {k}")
        params = _params(src, f"{key}.params", _table(src, f"{key}.params", d.get("params", {})))
        designs.append(
            Design(str(label), params, {**common, **_vary(src, f"{key}.vary", d.get("vary", {}))})
        )
    labels = [d.label for d in designs]
    if len(set(labels)) != len(labels):
        raise _fail(src, "design", f"labels must be unique: {labels}")
    return StudyConfig(
        name=str(doc.get("name", Path(source).stem)),
        title=str(doc.get("title", "")),
        description=str(doc.get("description", "")).strip(),
        seed=seed,
        n=n,
        designs=tuple(designs),
        disturbance=dist,
        initial=initial,
        options=options,
        source=src,
    )


def load_config(path_or_name: str | Path) -> StudyConfig:
    """A study from a TOML file, or a shipped study by name (see :func:`builtin_names`)."""
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        names = builtin_names()
        if str(path_or_name) not in names:
            raise InvalidParameterError(
                f"no study file {str(path_or_name)!r} and no shipped study of that name "
                f"(shipped: {', '.join(names)})"
            )
        res = resources.files("gimbal_rs") / "scenarios" / "montecarlo" / f"{path_or_name}.toml"
        return loads(res.read_text(), source=f"{path_or_name}.toml")
    try:
        text = p.read_text()
    except OSError as e:
        raise InvalidParameterError(f"cannot read study file {p}: {e}") from None
    return loads(text, source=str(p), base_dir=p.parent)


def run_config(
    cfg: StudyConfig,
    *,
    n: int | None = None,
    out: str | Path | None = None,
    client: Any = None,
    threads: int | None = None,
    progress: bool = False,
) -> dict[str, mc.MonteCarloResult]:
    """Run every design of a study; with ``out``, write ``<label>.parquet`` per design,
    ``comparison.png`` and ``summary.md`` there. Returns {label: result}."""
    results: dict[str, mc.MonteCarloResult] = {}
    count = cfg.n if n is None else n
    outdir = None if out is None else Path(out)
    if outdir is not None:
        outdir.mkdir(parents=True, exist_ok=True)
    for d in cfg.designs:
        try:
            r = mc.monte_carlo(
                d.params,
                count,
                seed=cfg.seed,
                disturbance=cfg.disturbance,
                vary=d.vary,
                initial=cfg.initial,
                client=client,
                threads=threads,
                progress=progress,
                label=d.label,
                **cfg.options,
            )
        except mc.MonteCarloInterrupted as e:
            results[d.label] = e.result
            if outdir is not None:
                _write(cfg, results, outdir)
            raise
        results[d.label] = r
    if outdir is not None:
        _write(cfg, results, outdir)
    return results


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def _write(cfg: StudyConfig, results: dict[str, mc.MonteCarloResult], outdir: Path) -> None:
    from . import mcplot

    for label, r in results.items():
        r.save_parquet(outdir / f"{_slug(label)}.parquet")
    mcplot.plot_comparison(results, path=outdir / "comparison.png", title=cfg.title or cfg.name)
    lines = [
        f"# {cfg.title or cfg.name}",
        "",
        cfg.description,
        "",
        f"seed {cfg.seed}, {cfg.options['t_end']:g} s per sample",
        "",
    ]
    cols = [
        "camera_deviation_max",
        "camera_rate_rms",
        "f_cam_peak",
        "excursion_phi",
        "lock_index_min",
    ]
    lines.append(
        "| design | samples ok | " + " | ".join(f"{c} p5 / p50 / p95" for c in cols) + " |"
    )
    lines.append("|" + " --- |" * (2 + len(cols)))
    for label, r in results.items():
        cells = []
        for c in cols:
            p = r.percentiles(c)
            cells.append(" / ".join(f"{x:.4g}" for x in p))
        lines.append(f"| {label} | {int(r.ok.sum())}/{len(r)} | " + " | ".join(cells) + " |")
    lines += ["", "Angles in rad, rates in rad/s, forces in N. Figure: comparison.png."]
    (outdir / "summary.md").write_text("\n".join(lines) + "\n")


# -- command line --------------------------------------------------------------------------------
def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``montecarlo`` to the ``gimbal-rs`` sub-commands."""
    p = subparsers.add_parser(
        "montecarlo",
        help="run a Monte Carlo study file (designs under random hand shake)",
        description="Run a Monte Carlo study (a TOML file or a shipped study: "
        f"{', '.join(builtin_names())}) and write Parquet tables, comparison.png and summary.md.",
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
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd)
    return p


def _cmd(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = replace(cfg, seed=args.seed)
    client = None
    if args.scheduler:
        from distributed import Client

        client = Client(args.scheduler)
    t0 = time.perf_counter()
    try:
        res = run_config(
            cfg,
            n=args.n,
            out=args.out,
            client=client,
            threads=args.threads,
            progress=not args.quiet,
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
