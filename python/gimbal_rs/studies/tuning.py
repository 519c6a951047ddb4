"""The tuned controllers of a scenario (``[tune]``, issue 25): for every variant the table names,
the auto-tune of its attitude controller (:func:`gimbal_rs.control.tune`), the loop analysis of
the initial and the tuned controller at the variant's start pose (Bode and Nyquist with their
margins), the jitter before and after on fresh hands, the Pareto front of jitter against power,
and the motor sizing (:func:`gimbal_rs.control.size_motors`) under the tuned controller on the
fresh hands; the summary's section about them, their figures and data files.

A ``[tune]`` table holds what a tune file's does (:func:`gimbal_rs.control.tune.options`, the
one parser: ``free`` and :data:`~gimbal_rs.control.tune.TUNE_KEYS`, poses in the file's angle
unit), with ``variant`` a label or an array of labels (default: every variant whose controller
holds or follows an attitude), and ``[tune.sizing]``: ``candidates`` (an array of motor tables,
the keys of ``[motors]``) and the budget (``torque_fraction``, ``saturated``, ``heating``, as
:class:`~gimbal_rs.control.SizingBudget`).
"""

from __future__ import annotations

import copy
import inspect
import math
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import GimbalError, InvalidParameterError

if TYPE_CHECKING:
    from .objects import Scenario, Variant
    from .schema import Validator

__all__ = ["TABLE_KEYS", "SIZING_KEYS", "TuneSpec", "TuneOutcome", "spec", "run_tune",
           "markdown", "write"]  # fmt: skip

#: The keys of a study file's ``[tune]`` table besides the search's (``free`` and TUNE_KEYS).
TABLE_KEYS = ("variant", "sizing")
#: The keys of ``[tune.sizing]``: the candidate motors and the budget's numbers.
SIZING_KEYS = ("candidates", "torque_fraction", "saturated", "heating")


def _tune_default(name: str) -> Any:
    """:func:`gimbal_rs.control.tune`'s default of ``name`` (said once, in its signature)."""
    from ..control.tune import tune

    return inspect.signature(tune).parameters[name].default


@dataclass(frozen=True, eq=False)
class TuneSpec:
    """A validated ``[tune]`` table.

    labels : the variants to tune, in the file's order.
    options : :func:`gimbal_rs.control.tune`'s keyword arguments (but ``q0``, each variant's
        start, and ``spread``), resolved (rad).
    candidates : the motors the sizing compares with each variant's own.
    budget : the sizing's budget (a SizingBudget).
    config : the resolved table (TOML-ready, rad).
    spread : per variant label, the designs of its ``spread`` ((GimbalParams, motors) pairs:
        the variant's, changed as each item says).
    """

    labels: tuple[str, ...]
    options: dict[str, Any]
    candidates: tuple[Any, ...] = ()
    budget: Any = None
    config: dict[str, Any] = field(default_factory=dict)
    spread: dict[str, list[Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return copy.deepcopy(self.config)

    def with_horizon(self, t_end: float) -> TuneSpec:
        """The tune's runs (and the sizing's) shortened to at most ``t_end`` s."""
        t = min(float(self.options.get("t_end", _tune_default("t_end"))), t_end)
        cfg = copy.deepcopy(self.config)
        cfg["t_end"] = t
        return replace(self, options={**self.options, "t_end": t}, config=cfg)


def _motor(v: Validator, key: str, t: object) -> tuple[Any, dict[str, Any]]:
    """One candidate motor (the same on every joint), read as ``[motors]`` reads one, and its
    resolved form."""
    from ..control import Motor
    from ..control import config as control_config
    from ..control.sizing import sizable

    table = v.table(key, t)
    v.check_keys(key, table, [k for k in control_config.MOTOR_KEYS if k != "enabled"])
    kw: dict[str, Any] = {k: control_config._motor_number(v, f"{key}.{k}", x, k)
                          for k, x in table.items()}
    try:
        m = sizable("the candidate", Motor(**kw))
    except InvalidParameterError as e:
        raise v.error(key, str(e)) from None
    return m, {k: x for k, x in kw.items() if math.isfinite(x)}


def _own_motor(variant: Variant) -> Any:
    """The variant's motor if it is one motor on every joint (what the sizing sizes)."""
    ms = variant.motors
    if not ms or any(m is None or m != ms[0] for m in ms):
        raise InvalidParameterError(
            "the sizing needs the same motor on every joint (give [motors] without per-joint "
            "tables)"
        )
    return ms[0]


def spec(v: Validator, key: str, t: object, variants: list[Variant]) -> TuneSpec:
    """A ``[tune]`` table of a study file, checked against its ``variants`` (each one tuned
    must hold or follow an attitude, with one motor on every joint that the sizing can size)."""
    from ..control import SizingBudget
    from ..control.sizing import sizable
    from ..control.tune import TUNE_KEYS, options

    table = v.table(key, t)
    v.check_keys(key, table, ("free", *TUNE_KEYS, *TABLE_KEYS))
    labels = [x.label for x in variants]
    if "variant" in table:
        raw = table["variant"]
        names = [raw] if isinstance(raw, str) else raw
        if not isinstance(names, list) or not names:
            raise v.fail(f"{key}.variant", "a variant label or a non-empty array of them", raw)
        chosen = []
        for i, n in enumerate(names):
            k = f"{key}.variant" + ("" if isinstance(raw, str) else f"[{i}]")
            n = v.string(k, n)
            if n not in labels:
                raise v.fail(k, f"a variant label (one of {', '.join(map(repr, labels))})", n)
            if n in chosen:
                raise v.fail(k, "each variant once", n)
            chosen.append(n)
    else:
        from ..control import AttitudeController

        chosen = [x.label for x in variants if isinstance(x.controller, AttitudeController)
                  and x.controller.target != "point"]  # fmt: skip
        if not chosen:
            raise v.error(key, "no variant has an attitude controller that holds or follows; "
                               "the tune tunes one (say which with variant = '...')")  # fmt: skip
    from ..control.tune import _tunable

    opts: dict[str, Any] = {}
    spreads: dict[str, list[Any]] = {}
    for x in (x for x in variants if x.label in chosen):
        where = f"{key} (variant {x.label!r})"
        try:
            _tunable(x.controller)
            sizable("its motors", _own_motor(x))
        except InvalidParameterError as e:
            raise v.error(where, str(e)) from None
        if x.expect != "ok":
            raise v.error(where, "a variant expected to fail cannot be tuned")
        opts = options(v, key, table, x.controller, x.config["params"], x.motors)
        spreads[x.label] = opts.pop("spread", [])
    sz = v.table(f"{key}.sizing", table.get("sizing", {}))
    v.check_keys(f"{key}.sizing", sz, SIZING_KEYS)
    cands = sz.get("candidates", [])
    if not isinstance(cands, list):
        raise v.fail(f"{key}.sizing.candidates", "an array of motor tables", cands)
    motors = [_motor(v, f"{key}.sizing.candidates[{i}]", c) for i, c in enumerate(cands)]
    budget_kw: dict[str, float] = {}
    for k in SIZING_KEYS[1:]:
        if k in sz:
            x = sz[k]
            budget_kw[k] = math.inf if k == "heating" and x == math.inf else v.number(
                f"{key}.sizing.{k}", x)  # fmt: skip
            try:  # the budget's own rule, naming the key
                SizingBudget(**{k: budget_kw[k]})
            except InvalidParameterError as e:
                raise v.error(f"{key}.sizing.{k}", str(e)) from None
    budget = SizingBudget(**budget_kw)
    cfg: dict[str, Any] = {"variant": chosen}
    if "spread" in table:
        cfg["spread"] = copy.deepcopy(table["spread"])  # (no angles: as given)
    for k, x in opts.items():
        if k == "free":
            cfg[k] = {g: list(b) for g, b in x.items()}
        elif k == "poses":
            cfg[k] = [list(p) for p in x]
        elif not (isinstance(x, float) and math.isinf(x)):
            cfg[k] = x
    cfg["sizing"] = {"candidates": [c for _, c in motors],
                     **{f.name: getattr(budget, f.name) for f in fields(budget)
                        if math.isfinite(getattr(budget, f.name))}}  # fmt: skip
    return TuneSpec(tuple(chosen), opts, tuple(m for m, _ in motors), budget, cfg, spreads)


@dataclass(eq=False)
class TuneOutcome:
    """One variant's tune.

    variant : Variant
    result : the TuneResult.
    analyses : {"initial": LoopAnalysis, "tuned": LoopAnalysis} at the variant's start pose.
    sizing : the SizingResult under the tuned controller, on the fresh hands.
    wall_time : s.
    skipped : why the variant was not tuned ('' when it was): the tune needs the ``tune`` and
        ``control`` extras (CMA-ES, python-control), which a plain install lacks; the study's
        simulations run without them and the summary says what to install.
    """

    variant: Any
    result: Any
    analyses: dict[str, Any]
    sizing: Any
    wall_time: float = 0.0
    skipped: str = ""


def run_tune(scenario: Scenario, variant: Variant) -> TuneOutcome:
    """Tune ``variant``'s controller as ``scenario``'s ``[tune]`` table says, analyse the loop
    before and after, and size the motors under the tuned controller.

    Raises
    ------
    GimbalError
        The message names scenario and variant.
    KeyboardInterrupt
        Ctrl-C during the search (which :func:`gimbal_rs.control.tune` answers with the best
        so far): ``gimbal-rs run`` stops, its folder unwritten, as for any run.
    """
    from ..control import analyze, size_motors, tune
    from ..errors import MissingDependencyError, optional

    s = scenario.tune
    assert s is not None
    try:  # what the tune and the loop analysis need: a plain install runs the rest
        optional("cma", "the study's [tune] table (gimbal_rs.control.tune)")
        optional("control", "the study's [tune] table (gimbal_rs.control.analyze)")
    except MissingDependencyError as e:
        return TuneOutcome(variant, None, {}, None, skipped=str(e))
    t0 = time.perf_counter()
    q0 = tuple(float(x) for x in variant.q0[:3])
    try:
        res = tune(variant.params, variant.motors, variant.controller, q0=q0,
                   spread=s.spread.get(variant.label, []), **s.options)  # fmt: skip
        if res.interrupted:  # Ctrl-C: the API returns the best so far; a study stops whole
            raise KeyboardInterrupt
        analyses = {label: analyze(variant.params, variant.motors, c, q0)
                    for label, c in (("initial", variant.controller),
                                     ("tuned", res.controller))}  # fmt: skip
        sizing = size_motors(variant.params, _own_motor(variant), res.controller,
                             candidates=s.candidates, n=res.meta["n"], seed=res.fresh_seed,
                             budget=s.budget, q0=q0, t_end=res.meta["t_end"])  # fmt: skip
    except GimbalError as e:
        raise type(e)(f"scenario {scenario.name!r}, variant {variant.label!r}: tune: {e}") \
            from None  # fmt: skip
    return TuneOutcome(variant, res, analyses, sizing, time.perf_counter() - t0)


def progress_line(name: str, o: TuneOutcome) -> str:
    """The progress line of one tune (no 'i/n': a variant's run has that)."""
    if o.skipped:
        return f"[{name}] tune of {o.variant.label!r} skipped: {o.skipped}"
    r = o.result
    gains = ", ".join(f"{k} = {x:.4g}" for k, x in r.gains.items())
    new, old = r.fresh["tuned"], r.fresh["initial"]
    return (f"[{name}] tune of {o.variant.label!r}: {gains}; jitter p95 {old.jitter:.3g} -> "
            f"{new.jitter:.3g} deg on fresh hands ({len(r.candidates)} candidates, "
            f"{o.wall_time:.1f} s)")


def _slug(label: str) -> str:
    from .writing import slug

    return slug(label)


def markdown(name: str, outcomes: list[TuneOutcome]) -> list[str]:
    """The summary's lines for one scenario's tunes ([] when there are none; a variant the
    missing extras left untuned says what to install)."""
    if not outcomes:
        return []
    lines = [f"### {name}: the tuned controllers", ""]
    for o in outcomes:
        if o.skipped:
            lines += [f"#### {o.variant.label}", "", f"Not tuned: {o.skipped}.", ""]
            continue
        r, m = o.result, o.result.meta
        stem = _slug(o.variant.label)
        free = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in m["free"].items())
        lines += [
            f"#### {o.variant.label}",
            "",
            f"CMA-ES over {free} (log scale), {r.iterations} generations, "
            f"{len(r.candidates)} candidates, each scored on the same {m['n']} hands of "
            f"{m['t_end']:g} s (seed {r.seed}): the p95 over hands of the RMS attitude error "
            "from the controller's own target. Constraints: gain margin >= "
            f"{m['gain_margin']:g} dB and phase margin >= {m['phase_margin']:g} deg at "
            f"{len(m['poses'])} pose(s) of {m['designs']} design(s), p95 time saturated <= "
            f"{m['saturated_budget']:g} % "
            + (f"and p95 power <= {m['power_budget']:g} W" if math.isfinite(m["power_budget"])
               else "(no power budget)")
            + f". {'The search was interrupted. ' if r.interrupted else ''}"
            + ("The tuned controller is the best feasible candidate." if r.feasible else
               "**No candidate met every constraint**: the initial controller is kept.")
            + f" On fresh hands (seed {r.fresh_seed}): the tuned controller, the initial one "
            "and the SimpleBGC-style baseline (kp raised until the loop rings, halved); then "
            f"the Pareto front ([figure]({name}/tune_pareto.png)). {o.wall_time:.1f} s.",
            "",
            r.markdown(),
            "",
            f"The loop at the start pose before and after "
            f"([Bode]({name}/tune_bode_{stem}.png), [Nyquist]({name}/tune_nyquist_{stem}.png)):",
            "",
            "| controller | stable | GM (dB) at (Hz) | PM (deg) at (Hz) | disk margin | "
            "bandwidth (Hz) |",
            "|---|---|---|---|---|---|",
        ]
        for label, la in o.analyses.items():
            lines.append(
                f"| {label} | {'yes' if la.stable else 'no'} | {la.gain_margin:.3g} "
                f"({la.gain_margin_frequency:.3g}) | {la.phase_margin:.3g} "
                f"({la.phase_margin_frequency:.3g}) | {la.disk_margin:.3g} | "
                f"{la.bandwidth:.3g} |"
            )
        sz = o.sizing
        pick = next((k for k, x in enumerate(sz.rows) if x.motor is sz.chosen), None)
        chosen = ("none of the candidates meets it" if pick is None and len(sz.rows) > 1
                  else "" if pick is None else f"the smallest that meets it: candidate {pick}")
        b = sz.budget
        lines += [
            "",
            f"Motor sizing under the tuned controller (the same motor on all three joints; "
            f"{sz.n} fresh hands, seed {sz.seed}); row 0 is the design's own motor. Budget: p99 "
            f"torque <= {b.torque_fraction:g} x the limit, p95 time saturated <= "
            f"{b.saturated:g} %" + (f", I^2 R <= {b.heating:g} W" if math.isfinite(b.heating)
                                    else "") + (f"; {chosen}." if chosen else "."),
            "",
            sz.markdown(),
            "",
        ]
    return lines


def _pareto_figure(name: str, outcomes: list[TuneOutcome]) -> Any:
    from ..control.loop import _figure

    fig = _figure(7.5, 5.0)
    ax = fig.subplots()
    for k, o in enumerate(outcomes):
        r, c = o.result, f"C{k}"
        feas = [x for x in r.candidates if x.feasible]
        if feas:
            ax.plot([x.figures.power for x in feas], [x.figures.jitter for x in feas], ".",
                    color=c, alpha=0.35, ms=4,
                    label=f"{o.variant.label}: feasible candidates")  # fmt: skip
        if r.pareto:
            ax.plot([x.figures.power for x in r.pareto], [x.figures.jitter for x in r.pareto],
                    "-o", color=c, ms=4, label=f"{o.variant.label}: Pareto front")  # fmt: skip
        first = r.candidates[0].figures
        if math.isfinite(first.jitter):
            ax.plot([first.power], [first.jitter], "s", color=c, mfc="none", ms=8,
                    label=f"{o.variant.label}: initial")  # fmt: skip
        best = [x for x in feas if x.gains == r.gains]
        if best:
            ax.plot([best[0].figures.power], [best[0].figures.jitter], "*", color=c, ms=12,
                    label=f"{o.variant.label}: tuned")  # fmt: skip
    ax.set_xlabel("p95 mean electrical power, all motors (W)")
    ax.set_ylabel("p95 RMS attitude error (deg)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{name}: jitter against power on the tuning hands", fontsize=10)
    fig.tight_layout()
    return fig


def write(name: str, outcomes: list[TuneOutcome], d: Path) -> list[Path]:
    """The tunes' figures (Bode and Nyquist per variant, the Pareto front) in ``d`` and data
    files (``data/<variant>.tune.npz``)."""
    from ..control.loop import bode_figure, nyquist_figure

    written: list[Path] = []
    outcomes = [o for o in outcomes if not o.skipped]
    if not outcomes:
        return written
    for o in outcomes:
        stem = _slug(o.variant.label)
        named = list(o.analyses.items())
        for kind, draw in (("bode", bode_figure), ("nyquist", nyquist_figure)):
            p = d / f"tune_{kind}_{stem}.png"
            draw(named, title=f"{name}: {o.variant.label}, before and after the tune").savefig(
                p, dpi=110)
            written.append(p)
        r = o.result
        names = list(r.gains)
        arrays: dict[str, Any] = {
            "gain_names": np.array(names),
            "candidate_gains": np.array([[c.gains[k] for k in names] for c in r.candidates]),
            "candidate_feasible": np.array([c.feasible for c in r.candidates]),
            **{f"candidate_{k}": np.array([getattr(c.figures, k) for c in r.candidates])
               for k in ("jitter", "jitter_median", "saturated", "power", "gain_margin",
                         "phase_margin")},
            "tuned_gains": np.array([r.gains[k] for k in names]),
            "fresh_labels": np.array(list(r.fresh)),
            **{f"fresh_{k}": np.array([getattr(f, k) for f in r.fresh.values()])
               for k in ("jitter", "jitter_median", "saturated", "power", "gain_margin",
                         "phase_margin")},
        }  # fmt: skip
        p = d / "data" / f"{stem}.tune.npz"
        np.savez_compressed(p, **arrays)
        written.append(p)
    p = d / "tune_pareto.png"
    _pareto_figure(name, outcomes).savefig(p, dpi=110)
    written.append(p)
    return written
