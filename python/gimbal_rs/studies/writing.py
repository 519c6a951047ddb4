"""A study folder: run scenarios and write their figures, animations, data, resolved configs and
``summary.md``, atomically (see :mod:`gimbal_rs.studies.folder`)."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, cast

from ..errors import GimbalError
from .folder import atomic_folder, hold_signals
from .objects import Scenario
from .running import ScenarioRun, run_scenario, stderr_progress
from .schema import ScenarioError
from .tomlwrite import to_toml

if TYPE_CHECKING:
    from ..simulate import SimulationResult

__all__ = ["slug", "write_study", "run_study"]


def slug(label: str) -> str:
    """A file-name stem from a variant label (letters, digits, '-' and '_' only)."""
    s = re.sub(r"[^A-Za-z0-9-]+", "_", label).strip("_")
    return s or "variant"


def write_study(
    runs: Sequence[ScenarioRun],
    out_dir: str | os.PathLike[str],
    *,
    animate: bool = True,
    progress: Callable[[str], None] | None = stderr_progress,
    started: float | None = None,
) -> list[Path]:
    """Write figures, animation, data, resolved configs and ``summary.md`` of ``runs`` into the
    existing, empty folder ``out_dir`` (one sub-folder per scenario); ``started`` is the
    ``time.perf_counter()`` at which the study began (for the summary).

    Returns the files written."""
    from .. import plot, summary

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
            stem = slug(r.variant.label)
            while stem in used:
                stem += "_"
            used.add(stem)
            # completed() keeps the runs with a result.
            res = cast("SimulationResult", r.result)
            written += summary.write_data(
                res, d / "data" / stem, csv=sc.output.csv, label=r.variant.label
            )
        if sr.design:
            written += _write_design(sr, d)
        if sr.tune:
            from . import tuning

            written += tuning.write(sc.name, sr.tune, d)
            if progress is not None:
                for o in sr.tune:
                    progress(tuning.progress_line(sc.name, o))
        named = [(r.variant.label, r.result) for r in done]
        for kind in sc.output.plots if named else ():
            fig = plot.figure(kind, named, title=sc.name)
            if fig is None:
                continue
            p = d / f"{kind}.png"
            fig.savefig(p, dpi=110)
            written.append(p)
        if animate and sc.output.animate is not None:
            r = next(r for r in done if r.variant.label == sc.output.animate)
            res = cast("SimulationResult", r.result)  # done holds the runs with a result
            t0 = time.perf_counter()
            view, follow = sc.output.view or plot.VIEW, sc.output.follow
            written += plot.animate(
                res,
                d / "animation.gif",
                frames=sc.output.frames,
                title=f"{sc.name}: {r.variant.label}",
                view=view,
                follow=follow,
            )
            if sc.output.stills:
                p = d / "stills.png"
                plot.stills(
                    res,
                    sc.output.stills,
                    title=f"{sc.name}: {r.variant.label}",
                    view=view,
                    follow=follow,
                ).savefig(p, dpi=100)
                written.append(p)
            if progress is not None:
                progress(
                    f"[{sc.name}] animation of {r.variant.label!r}: "
                    f"{sc.output.frames} frames, {time.perf_counter() - t0:.1f} s"
                )
    p = out / "summary.md"
    total = None if started is None else time.perf_counter() - started
    text = summary.markdown(runs, total_time=total)
    designed = [sr for sr in runs if sr.design]
    if designed:
        from .design import markdown as design_markdown

        text += "\n## The designer's questions\n\n"
        for sr in designed:
            text += "\n".join(design_markdown(sr.scenario.name, sr.design)) + "\n"
    tuned = [sr for sr in runs if sr.tune]
    if tuned:
        from .tuning import markdown as tune_markdown

        text += "\n## The tuned controllers\n\n"
        for sr in tuned:
            text += "\n".join(tune_markdown(sr.scenario.name, sr.tune)) + "\n"
    p.write_text(text, "utf-8")
    written.append(p)
    return written


def _write_design(sr: ScenarioRun, d: Path) -> list[Path]:
    """The designer's figures (holding-torque map, held trajectories, modes) and data files
    (``data/<variant>.designer.npz``)."""
    from .. import designplot
    from .design import write_data

    written: list[Path] = []
    used: set[str] = set()
    for o in sr.design:
        stem = slug(o.variant.label)
        while stem in used:
            stem += "_"
        used.add(stem)
        written += write_data(o, d / "data" / stem)
    name = sr.scenario.name
    for kind, fig in (
        ("holding_map", designplot.holding_map(sr.design, title=name)),
        ("holding", designplot.holding(sr.design, title=name)),
        ("indices", designplot.indices(sr.design, title=name)),
        ("modes", designplot.modes(sr.design, title=name)),
    ):
        if fig is not None:
            p = d / f"{kind}.png"
            fig.savefig(p, dpi=110)
            written.append(p)
    return written


def run_study(
    scenarios: Iterable[Scenario],
    out_dir: str | os.PathLike[str],
    *,
    animate: bool = True,
    overwrite: bool = True,
    force: bool = False,
    progress: Callable[[str], None] | None = stderr_progress,
) -> list[ScenarioRun]:
    """Run ``scenarios`` and write their study folder ``out_dir`` atomically.

    Everything is written into a temporary folder beside ``out_dir`` and renamed into place only
    when every variant gave its expected outcome and every file was written; a failure, Ctrl-C or
    SIGTERM leaves no half-finished folder (an existing study folder from an earlier run is
    replaced only on success). Once every variant has run, a Ctrl-C or SIGTERM does not discard
    the finished simulations: it waits until their folder is complete and in place, then is
    raised (KeyboardInterrupt, or ``SystemExit(143)``; ``gimbal-rs run`` exits 130 or 143).

    Parameters
    ----------
    scenarios : iterable of Scenario
        Validated scenarios (see :func:`gimbal_rs.scenario.load`); their names must be distinct.
    out_dir : path
        The output folder.
    animate : bool
        Write the animations and stills the scenarios ask for.
    overwrite : bool
        Replace an existing gimbal-rs output folder of the same scenarios; a non-empty folder
        that is not one is never replaced.
    force : bool
        Also replace an output folder that holds other scenarios' output.
    progress : callable or None
        Receives one line per variant (default: stderr).

    Raises
    ------
    GimbalError
        A variant failed (the message names scenario and variant), or the folder is not
        replaceable or not writable. ScenarioError for duplicate scenario names.
    """
    scenarios = list(scenarios)
    names = [s.name for s in scenarios]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ScenarioError(f"two scenarios share the name {dup[0]!r}; their folders would clash")
    t_start = time.perf_counter()
    mark = "written by gimbal-rs run\n"
    with atomic_folder(
        out_dir, overwrite=overwrite, marker_text=mark, studies=names, force=force
    ) as tmp:
        runs = []
        for s in scenarios:
            sr = run_scenario(s, progress)
            runs.append(sr)
            if not sr.ok:
                bad = next(r for r in sr.runs if not r.ok)
                raise GimbalError(f"scenario {s.name!r} ({s.source}): {bad.problem()}")
        # Every simulation has finished: writing their files is not cut short (the
        # mechanism of gimbal-rs montecarlo): a Ctrl-C or SIGTERM from here on is held until
        # the folder is complete and in place, then raised.
        hold_signals()
        write_study(runs, tmp, animate=animate, progress=progress, started=t_start)
    return runs
