"""Key numbers of simulation results (peak camera force, energy drift, oscillation periods, lock
index, integrator statistics), the study's ``summary.md``, and NPZ/CSV export of a result."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from ._files import output_path, writing
from .simulate import DERIVED

if TYPE_CHECKING:
    from .simulate import SimulationResult
    from .studies.objects import Variant
    from .studies.running import ScenarioRun

__all__ = [
    "Oscillation",
    "oscillation",
    "energy_drift",
    "conservative",
    "write_data",
    "markdown",
    "ARRAY_FIELDS",
]

FloatArray = NDArray[np.float64]

#: The array fields of a result that go into its NPZ file: the states and every derived output
#: (``SimulationResult``'s own list); a run with motors or a controller adds every array of its
#: ``control`` as ``control.<name>``.
ARRAY_FIELDS: tuple[str, ...] = ("t", "y", "q", "qd", "qdd", *DERIVED)

#: Significant digits of a study's CSV files.
CSV_DIGITS = 10


@dataclass(frozen=True)
class Oscillation:
    """Period and amplitude of one coordinate's oscillation.

    Attributes
    ----------
    coordinate : str
    amplitude : float
        Half the peak-to-peak range (rad, or m for x).
    centre : float
        Middle of the range.
    period : float
        Mean time between upward crossings of the centre (s); NaN if fewer than two crossings.
    cycles : int
        Number of full cycles the period is averaged over.
    """

    coordinate: str
    amplitude: float
    centre: float
    period: float
    cycles: int


def oscillation(t: FloatArray, y: FloatArray, coordinate: str = "") -> Oscillation:
    """Amplitude and period of the oscillation ``y(t)`` about the middle of its range.

    The period is the mean spacing of upward crossings of the centre line, each located by linear
    interpolation between samples.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    lo, hi = float(y.min()), float(y.max())
    centre = 0.5 * (lo + hi)
    s = y - centre
    i = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    tc = t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])
    period = float(np.mean(np.diff(tc))) if tc.size >= 2 else math.nan
    return Oscillation(coordinate, 0.5 * (hi - lo), centre, period, max(0, int(tc.size) - 1))


def conservative(result: SimulationResult) -> bool:
    """True when energy must be conserved: fixed base, no damping, no joint torques."""
    base_fixed = getattr(result.base, "kind", "") == "fixed"
    damping = np.asarray(getattr(result.params, "damping", np.zeros(3)))
    return base_fixed and not np.any(damping)


def energy_drift(result: SimulationResult) -> tuple[float, float]:
    """``max |E - E(0)|`` (J), and the same relative to the run's energy scale
    (``max T + max V - min V``)."""
    e = np.asarray(result.E)
    if e.size == 0:  # a run with no output times (t_eval=[]): nothing drifted that was seen
        return 0.0, 0.0
    drift = float(np.max(np.abs(e - e[0])))
    v = np.asarray(result.V)
    scale = float(np.max(result.T) + np.ptp(v))
    return drift, drift / scale if scale > 0 else math.nan


def write_data(
    result: SimulationResult, stem: str | Path, *, csv: bool = True, label: str = ""
) -> list[Path]:
    """Write ``result`` to ``stem.npz`` (every array field, the control arrays, each event's
    times and states, the impacts, the coordinate names and the integrator statistics) and,
    with ``csv``, every column of its table
    (``SimulationResult.table``, headers with units) to ``stem.csv``.

    Returns the paths written."""
    stem = Path(stem)
    arrays: dict[str, Any] = {
        f: np.asarray(getattr(result, f))
        for f in ARRAY_FIELDS
        if getattr(result, f, None) is not None
    }
    control = getattr(result, "control", None)
    if control is not None:
        # (A rigid run has no rotors: those fields are None and not written.)
        arrays.update({f"control.{f.name}": np.asarray(getattr(control, f.name))
                       for f in dataclasses.fields(control)
                       if getattr(control, f.name) is not None})  # fmt: skip
    # Events and impacts are not rows of the table: each event's times and states, and the
    # impacts as rows of their fields (impact_fields).
    for i, (te, ye) in enumerate(zip(getattr(result, "t_events", None) or (),
                                     getattr(result, "y_events", None) or (), strict=True)):
        arrays[f"t_events.{i}"], arrays[f"y_events.{i}"] = np.asarray(te), np.asarray(ye)
    impacts = tuple(getattr(result, "impacts", ()))
    if impacts:
        arrays["impacts"] = np.array([tuple(x) for x in impacts], dtype=np.float64)
        arrays["impact_fields"] = np.array(type(impacts[0])._fields)
    arrays["coordinates"] = np.array(result.coordinates)
    arrays["label"] = np.array(label)
    for k in ("nfev", "n_accepted", "n_rejected", "status"):
        arrays[k] = np.array(int(getattr(result, k)))
    arrays["params"] = np.asarray(result.params.to_array())
    npz = output_path(stem.parent / f"{stem.name}.npz", "write_data")
    with writing(npz, "write_data"):
        np.savez_compressed(npz, **arrays)
    out = [npz]
    if csv:
        path = stem.parent / f"{stem.name}.csv"
        result.to_csv(path, units=True, digits=CSV_DIGITS)
        out.append(path)
    return out


# -- summary.md --------------------------------------------------------------------------------
def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def _base_text(result: SimulationResult | None, variant: Variant) -> str:
    kind = getattr(variant.base, "kind", "?")
    return {"fixed": "fixed", "force": "force-driven", "prescribed": "prescribed"}.get(kind, kind)


_SINGULAR_WHY = (
    "In the report's point-mass model the balanced camera's centre of mass sits on motor 3's "
    "axis (z_B), and a point mass has no rotational inertia: nothing resists ψ'', so the mass "
    "matrix has a zero row and column and the equations of motion are ill-posed. The simulator "
    "refuses to integrate it rather than produce the report's high-frequency force oscillations; "
    "giving the camera an inertia tensor (the balanced preset does: a solid box) fixes it."
)


def markdown(runs: Sequence[ScenarioRun], *, total_time: float | None = None) -> str:
    """The study's ``summary.md`` from a list of :class:`gimbal_rs.scenario.ScenarioRun`."""
    try:
        from importlib.metadata import version

        ver = version("gimbal_rs")
    except Exception:  # pragma: no cover - not installed as a distribution
        ver = "unknown"
    lines = ["# gimbal_rs study summary", ""]
    stamp = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    head = f"Written {stamp} by gimbal_rs {ver}"
    if total_time is not None:
        head += f"; the whole study took {total_time:.1f} s"
    lines += [head + ".", ""]
    lines += ["| scenario | variants | figures |", "| --- | --- | --- |"]
    for sr in runs:
        sc = sr.scenario
        figs = ", ".join(f"[{k}]({sc.name}/{k}.png)" for k in sc.output.plots)
        if sc.output.animate is not None:
            figs += f", [animation]({sc.name}/animation.gif)"
        lines.append(f"| [{sc.name}](#{sc.name.replace('_', '-')}) | {len(sc.variants)} | {figs} |")
    lines.append("")
    for sr in runs:
        lines += _scenario_section(sr)
    lines += [
        "## Columns",
        "",
        "- *peak \\|F_cam\\|*: largest magnitude of the force the gimbal exerts on the camera "
        "(N); *range* is its max minus min (a balanced camera on a still base feels only its "
        "weight mc·g, so its range is ~0).",
        "- *energy*: for undriven, undamped runs on a fixed base, `max |E − E(0)|` (J) and "
        "relative to the run's energy scale (max T + range of V): the integrator's drift. For "
        "driven or damped runs, the change `E(end) − E(0)` (J): the work done on the gimbal by "
        "the base and the damping, physics, not drift.",
        "- *min lock index*: smallest |sin φ| (0 at gimbal lock).",
        "- *steps*: accepted (rejected) integrator steps; *evals*: right-hand-side evaluations; "
        "*wall*: time in `simulate`.",
        "",
    ]
    return "\n".join(lines)


def _scenario_section(sr: ScenarioRun) -> list[str]:
    sc = sr.scenario
    lines = [f"## {sc.name}", "", f"**{sc.title}**", ""]
    if sc.description:
        lines += [sc.description, ""]
    lines += [
        f"Source: `{sc.source}`; resolved config: `{sc.name}/config.toml`; data: "
        f"`{sc.name}/data/`.",
        "",
    ]
    lines += [
        "| variant | base | peak \\|F_cam\\| (N) | \\|F_cam\\| range (N) | energy (J) "
        "| min lock index | steps | evals | wall (ms) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    notes: list[str] = []
    for r in sr.runs:
        v = r.variant
        res = r.result
        if res is None:
            lines.append(
                f"| {v.label} | {_base_text(None, v)} | singular | – | – | – | – | – "
                f"| {r.wall_time * 1e3:.0f} |"
            )
            err = r.error
            where = []
            coordinate, t_err = getattr(err, "coordinate", None), getattr(err, "t", None)
            if coordinate:
                where.append(f"coordinate `{coordinate}`")
            if t_err is not None:
                where.append(f"t = {t_err:g} s")
            notes += [
                f"**{v.label}: the mass matrix is singular** "
                f"({type(err).__name__}{', ' + ', '.join(where) if where else ''}). "
                + (f"{v.description} " if v.description else "")
                + "The simulator says:",
                "",
                f"> {err}",
                "",
                _SINGULAR_WHY,
                "",
            ]
            continue
        fmag = np.linalg.norm(np.asarray(res.F_cam), axis=1)
        if conservative(res):
            drift, rel = energy_drift(res)
            etext = f"drift {_fmt(drift)} ({_fmt(rel)} rel.)"
        else:
            e = np.asarray(res.E)
            etext = f"Δ {_fmt(float(e[-1] - e[0]))} (work done)"
        lines.append(
            f"| {v.label} | {_base_text(res, v)} | {_fmt(float(fmag.max()))} "
            f"| {_fmt(float(np.ptp(fmag)))} | {etext} | {_fmt(float(np.min(res.lock_index)))} "
            f"| {res.n_accepted} ({res.n_rejected}) | {res.nfev} | {r.wall_time * 1e3:.0f} |"
        )
    lines.append("")
    described = [r for r in sr.runs if r.variant.description and r.result is not None]
    if described:
        lines += [f"- *{r.variant.label}*: {r.variant.description}" for r in described]
        lines.append("")
    lines += notes
    for r in sr.runs:
        for w in getattr(r.result, "warnings", ()):
            lines += [f"**{r.variant.label}: warning.** {w}", ""]
    if sc.output.oscillation:
        lines += _oscillation_table(sr)
    from .control.analysis import summary_lines

    lines += summary_lines(sr)
    return lines


def _oscillation_table(sr: ScenarioRun) -> list[str]:
    lines = [
        "Oscillation of each joint angle (amplitude = half the peak-to-peak range; period = "
        "mean time between upward crossings of the range's centre):",
        "",
        "| variant | coordinate | amplitude (deg) | centre (deg) | period (s) | cycles |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in sr.completed():
        res = cast("SimulationResult", r.result)  # completed() keeps the runs with a result
        for j, c in enumerate(tuple(res.coordinates)[:3]):
            y = np.asarray(res.q)[:, j]
            o = oscillation(res.t, y, c)
            if math.degrees(o.amplitude) < 0.5:
                continue
            if 2.0 * o.amplitude > 2.0 * math.pi:
                lines.append(
                    f"| {r.variant.label} | {c} | turns through "
                    f"{math.degrees(2 * o.amplitude):.0f} deg (no oscillation) | – | – | – |"
                )
                continue
            lines.append(
                f"| {r.variant.label} | {c} | {math.degrees(o.amplitude):.2f} | "
                f"{math.degrees(o.centre):.2f} | {_fmt(o.period, 4)} | {o.cycles} |"
            )
    lines.append("")
    return lines
