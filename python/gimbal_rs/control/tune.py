"""Auto-tune of the powered gimbal (issue 25): the controller's free gains chosen to minimise the
camera's attitude error over a population of hands, subject to stability margins and budgets.

:func:`tune` draws ``n`` hands from a :class:`~gimbal_rs.montecarlo.DisturbanceModel`
(:func:`hands`), runs them all through the Rust core's lanes (``run_batch`` with the same hands,
start and sensor noise at every candidate: common random numbers), and scores each candidate by
:func:`jitter`: the p95 over hands of each run's RMS attitude error from the controller's own
target (the core's ``attitude_error_rms`` column, over the run's steps: simulate's
``attitude_error``, the follow heading included). A candidate is feasible when
:func:`gimbal_rs.control.analyze` gives at least ``gain_margin`` dB and ``phase_margin`` deg at
every pose of ``poses`` (the start pose always among them) for the nominal design and every
design of ``spread``, and its p95 time saturated and p95 mean electrical power are within their
budgets. CMA-ES (``cma``, the ``tune`` extra) searches the log of the free gains; an infeasible
candidate scores above every feasible one by how far it misses.
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import array, count, real, short
from ..base import PrescribedBase, _rx, _rz
from ..errors import GimbalWarning, InvalidParameterError, optional
from ..montecarlo import DisturbanceModel, MonteCarloInterrupted, run_batch
from ..montecarlo.distributions import Distribution
from ..montecarlo.progress import _Progress
from ..params import GimbalParams
from ..profiles import sum_of_sines
from . import AttitudeController, Controller
from .analysis import follow_error
from .loop import analyze

if TYPE_CHECKING:
    from ..studies.schema import Validator

__all__ = [
    "tune",
    "TuneResult",
    "Figures",
    "Candidate",
    "hands",
    "attitude_error_rms",
    "simplebgc_baseline",
    "START_POSE",
    "GAIN_MARGIN",
    "PHASE_MARGIN",
    "TUNE_KEYS",
    "options",
    "load_tune",
]

FloatArray = NDArray[np.float64]

#: The default start pose (rad): the stabilised scenario's camera at phi = 90 deg.
START_POSE = (0.0, math.pi / 2, 0.0)
#: The default margins a tuned loop keeps (dB, deg).
GAIN_MARGIN = 6.0
PHASE_MARGIN = 45.0
_CHANNELS = ("px", "py", "pz", "roll", "pitch", "yaw")
_JOINTS = ("rho", "phi", "psi")


# --------------------------------------------------------------------------------------------
# The population
# --------------------------------------------------------------------------------------------
def _draw(d: Distribution, rng: np.random.Generator) -> float:
    """One draw of ``d`` (the core's laws, from a numpy stream)."""
    a = d.args
    if d.kind == "fixed":
        return a[0]
    if d.kind == "uniform":
        return float(rng.uniform(a[0], a[1]))
    if d.kind == "normal":
        return float(rng.normal(a[0], a[1]))
    if d.kind == "truncnormal":
        while True:
            x = float(rng.normal(a[0], a[1]))
            if a[2] <= x <= a[3]:
                return x
    if d.kind == "lognormal":
        return float(rng.lognormal(a[0], a[1]))
    if d.kind == "triangular":
        return float(rng.triangular(a[0], a[1], a[2]))
    return float(rng.choice(np.asarray(a)))  # choice


def hands(disturbance: DisturbanceModel, n: int, seed: int) -> list[PrescribedBase]:
    """``n`` hands drawn from ``disturbance``'s components (its laws: band frequencies uniform,
    weights ``0.25 + 0.75 u``, phases uniform, accelerations as displacements ``a / omega^2``),
    from numpy's stream seeded by ``seed``: hand ``i`` depends on (seed, i) only. A recorded
    motion table is not drawn (refused)."""
    if not isinstance(disturbance, DisturbanceModel):
        raise InvalidParameterError(
            f"hands = {short(disturbance)}: expected a gimbal_rs.montecarlo.DisturbanceModel"
        )
    if disturbance.spec()[1] is not None:
        raise InvalidParameterError(
            "tune: a recorded motion table cannot be redrawn per hand; give a DisturbanceModel "
            "of components (DisturbanceModel.default(), .standing(), ...)"
        )
    n = count("n", n, lo=1)
    seed = count("seed", seed, hi=2**63 - 1)
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        terms: dict[str, list[tuple[float, float, float]]] = {c: [] for c in _CHANNELS}
        offsets = dict.fromkeys(_CHANNELS, 0.0)
        for comp in disturbance.components:
            f0 = _draw(comp.fundamental, rng) if comp.kind == "harmonics" else 0.0  # type: ignore[arg-type]
            for ch in comp.channels:
                amp = _draw(comp.amplitude, rng)
                if comp.kind == "constant":
                    offsets[ch] += amp
                    continue
                if comp.kind == "band":
                    k = comp.terms
                    f = rng.uniform(comp.band[0], comp.band[1], k)
                    w = 0.25 + 0.75 * rng.uniform(size=k)
                    ph = rng.uniform(0.0, 2 * math.pi, k)
                    share = w / w.sum()
                else:
                    rel = np.array([r for _, r in comp.harmonics])
                    f = f0 * np.array([m for m, _ in comp.harmonics])
                    ph = rng.uniform(0.0, 2 * math.pi, len(rel))
                    share = rel / rel.sum()
                for fk, sk, pk in zip(f, share, ph, strict=True):
                    a = amp * sk
                    if comp.quantity == "acceleration":
                        a /= (2 * math.pi * fk) ** 2
                    terms[ch].append((float(a), float(fk), float(pk)))
        chans = {c: sum_of_sines([a for a, _, _ in terms[c]], [f for _, f, _ in terms[c]],
                                 [p for _, _, p in terms[c]], offsets[c])  # fmt: skip
                 for c in _CHANNELS if terms[c] or offsets[c]}  # fmt: skip
        out.append(PrescribedBase(**chans))  # type: ignore[arg-type]
    return out


def attitude_error_rms(controller: Controller, bases: Sequence[PrescribedBase], t: FloatArray,
                       q: FloatArray, *, r_h: FloatArray | None = None) -> FloatArray:  # fmt: skip
    """Each run's RMS (deg) attitude error from an ideal follow or hold target, from recorded
    joint angles: the follow target (:func:`gimbal_rs.control.analysis.follow_error` with the
    controller's ``follow_tau``, updated over the output intervals) or, for "hold", the start
    orientation held. ``q`` (n, len(t), 3) joint angles of the runs on ``bases``; ``r_h``
    (n, len(t), 3, 3), if given, the bases' orientations at ``t``. A post-processing check of
    recorded runs: the tune scores by the core's ``attitude_error_rms`` column, the error from
    the controller's own state (its sampled follow heading, shaping included)."""
    tau = (controller.follow_tau if isinstance(controller, AttitudeController)
           and controller.target == "follow" else math.inf)  # fmt: skip
    r_h = np.stack([b.pose(t)[1] for b in bases]) if r_h is None else r_h
    q = np.asarray(q, dtype=np.float64)
    # R_C = R_H Rz(rho) Rx(phi) Rz(psi), as studies.orientations, and the errors of all runs
    # at once
    r_c = r_h @ _rz(q[..., 0]) @ _rx(q[..., 1]) @ _rz(q[..., 2])
    e = follow_error(t, r_h, r_c, tau)
    return np.asarray(np.sqrt(np.mean(e**2, axis=-1)))


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Figures:
    """A controller's numbers over a population of hands.

    jitter : p95 over hands of each run's RMS attitude error from the target, deg.
    jitter_median : the median of the same, deg.
    saturated : the largest over the motors of the p95 time saturated, % of the run.
    power : p95 over hands of the run's mean electrical power (all motors), W.
    gain_margin, phase_margin : the smallest over the poses and designs checked (dB, deg).
    failed : runs that did not finish (their hands count as missed).
    warnings : the messages of the warnings the runs raised (a candidate's warnings are
        recorded here rather than issued: the margins are the search's stability check).
    """

    jitter: float
    jitter_median: float
    saturated: float
    power: float
    gain_margin: float
    phase_margin: float
    failed: int
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Candidate:
    """One evaluated set of free gains, its figures on the tuning hands and whether it meets
    every constraint."""

    gains: dict[str, float]
    figures: Figures
    feasible: bool


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found.

    controller : the tuned controller (the best feasible candidate; the initial controller when
        none was feasible, with ``feasible`` False).
    gains : its free gains.
    fresh : figures on fresh hands (``fresh_seed``) of "tuned", "initial" (the controller given)
        and "baseline" (:func:`simplebgc_baseline`).
    candidates : every candidate evaluated, in order; ``pareto`` the feasible ones no other
        feasible one beats on both jitter and power, by increasing power.
    baseline : the SimpleBGC-style controller.
    interrupted : Ctrl-C stopped the search (the best so far is returned).
    """

    controller: Controller
    gains: dict[str, float]
    feasible: bool
    fresh: dict[str, Figures]
    candidates: tuple[Candidate, ...]
    pareto: tuple[Candidate, ...]
    baseline: Controller
    iterations: int
    interrupted: bool
    seed: int
    fresh_seed: int
    meta: dict[str, Any] = field(default_factory=dict)

    def markdown(self) -> str:
        """The fresh-hands comparison and the Pareto front as markdown tables."""
        lines = ["| controller | " + " | ".join(self.gains) + " | jitter p95 (deg) | "
                 "jitter median (deg) | saturated p95 (%) | power p95 (W) | GM (dB) | "
                 "PM (deg) |", "|" + "---|" * (len(self.gains) + 7)]  # fmt: skip
        ctrls = {"tuned": self.controller, "initial": self.meta["initial"],
                 "baseline": self.baseline}  # fmt: skip
        for label, fig in self.fresh.items():
            gs = " | ".join(f"{_gain(ctrls[label], k):.4g}" for k in self.gains)
            lines.append(f"| {label} | {gs} | {fig.jitter:.4g} | {fig.jitter_median:.4g} | "
                         f"{fig.saturated:.3g} | {fig.power:.4g} | {fig.gain_margin:.3g} | "
                         f"{fig.phase_margin:.3g} |")  # fmt: skip
        lines += ["", "Pareto front (tuning hands): jitter against power", "",
                  "| " + " | ".join(self.gains) + " | jitter p95 (deg) | power p95 (W) |",
                  "|" + "---|" * (len(self.gains) + 2)]  # fmt: skip
        for c in self.pareto:
            lines.append("| " + " | ".join(f"{c.gains[k]:.4g}" for k in self.gains)
                         + f" | {c.figures.jitter:.4g} | {c.figures.power:.4g} |")  # fmt: skip
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------------
#: The camera axes of an attitude law's per-axis gains (free names ``kp.pitch`` etc.).
_AXES = ("pitch", "roll", "yaw")


def _filter_names(controller: Controller) -> list[str]:
    """The free names of the filters ``controller`` has: ``gyro_lowpass.cutoff`` (``.q``),
    ``dterm_lowpass.cutoff`` (``.q``), ``notches.<k>.centre`` (``.width``; the depth, in
    negative dB, is not searched on a log scale)."""
    out = []
    for n in ("gyro_lowpass", "dterm_lowpass"):
        if getattr(controller, n, None) is not None:
            out += [f"{n}.cutoff", f"{n}.q"]
    for k in range(len(getattr(controller, "notches", ()))):
        out += [f"notches.{k}.centre", f"notches.{k}.width"]
    return out


def _gain(controller: Controller, name: str) -> float:
    """A free number's value: a field, one axis of an attitude gain (``kp.pitch``) or a
    filter's number (:func:`_filter_names`); a gain given per axis read as a whole (``kp``)
    is its largest."""
    g, _, rest = name.partition(".")
    v = getattr(controller, g)
    if rest and g in ("kp", "ki", "kd"):
        return float(controller.gains(g)[_AXES.index(rest)])  # type: ignore[attr-defined]
    if g == "notches":
        k, _, f = rest.partition(".")
        return float(getattr(v[int(k)], f))
    if rest:
        return float(getattr(v, rest))
    return float(max(v)) if isinstance(v, tuple) else float(v)


def _with(controller: Controller, gains: Mapping[str, float]) -> Controller:
    """``controller`` with ``gains`` replaced (checked as the controller checks them): a
    field's name sets it (``kp``: the same gain about every axis), ``kp.pitch`` (``.roll``,
    ``.yaw``) one axis of an attitude gain, a filter's name (:func:`_filter_names`) that
    filter's number."""
    whole = {k: x for k, x in gains.items() if "." not in k}
    out: Any = replace(cast(Any, controller), **whole)
    parts: dict[str, Any] = {}
    for k, x in gains.items():
        g, _, rest = k.partition(".")
        if not rest:
            continue
        if g in ("kp", "ki", "kd"):
            parts.setdefault(g, list(out.gains(g)))[_AXES.index(rest)] = x
        elif g == "notches":
            n, _, f = rest.partition(".")
            ns = parts.setdefault(g, list(out.notches))
            ns[int(n)] = replace(ns[int(n)], **{f: x})
        else:
            parts[g] = replace(parts.get(g, getattr(out, g)), **{rest: x})
    if parts:
        out = replace(out, **{g: tuple(v) if isinstance(v, list) else v
                              for g, v in parts.items()})  # fmt: skip
    return out  # type: ignore[no-any-return]


def _free(controller: Controller, free: object) -> dict[str, tuple[float, float]]:
    if not isinstance(free, Mapping) or not free:
        raise InvalidParameterError(
            f"tune: free = {short(free)}: give a mapping {{gain: (low, high)}}, e.g. "
            "{'kp': (5.0, 200.0), 'kd': (0.1, 5.0)}"
        )
    names = [f.name for f in fields(controller)
             if f.name != "rate" and (isinstance(getattr(controller, f.name), float)
                                      or f.name in ("kp", "ki", "kd"))]  # fmt: skip
    names += [f"{g}.{a}" for g in ("kp", "ki", "kd") for a in _AXES]
    names += _filter_names(controller)
    out = {}
    for k, v in free.items():
        if k not in names:
            raise InvalidParameterError(
                f"tune: free gain {k!r} is not a number of {type(controller).__name__}; "
                f"expected one of {names}"
            )
        b = array(f"tune: free[{k!r}]", v, shape=(2,), finite=True, expected="(low, high)")
        lo, hi = float(b[0]), float(b[1])
        if not 0.0 < lo < hi:
            raise InvalidParameterError(
                f"tune: free[{k!r}] = ({lo:g}, {hi:g}): the bounds must satisfy 0 < low < high "
                "(the search runs over the gains' logarithms)"
            )
        out[k] = (lo, hi)
    return out


def _designs(params: GimbalParams, motors: object, spread: object) -> list[tuple[GimbalParams,
                                                                                  object]]:
    if not isinstance(spread, Sequence) or isinstance(spread, str):
        raise InvalidParameterError(
            f"tune: spread = {short(spread)}: give a sequence of GimbalParams or "
            "(GimbalParams, motors) pairs (payload, balance and motor-constant variants)"
        )
    out: list[tuple[GimbalParams, object]] = [(params, motors)]
    for s in spread:
        pair = (s, motors) if isinstance(s, GimbalParams) else tuple(s) \
            if isinstance(s, (tuple, list)) else ()  # fmt: skip
        if len(pair) != 2 or not isinstance(pair[0], GimbalParams):
            raise InvalidParameterError(
                f"tune: spread item {short(s)}: expected a GimbalParams or a (GimbalParams, "
                "motors) pair"
            )
        out.append((pair[0], pair[1]))
    return out


def _margins(designs: Sequence[tuple[GimbalParams, object]], controller: Controller,
             poses: Sequence[FloatArray]) -> tuple[float, float]:  # fmt: skip
    gm, pm = math.inf, math.inf
    for p, m in designs:
        for q in poses:
            la = analyze(p, m, controller, q)
            # an unstable loop's gain margin is negative (how far to scale down): graded, so
            # that the search is led back; its phase margin counts as none
            gm, pm = min(gm, la.gain_margin), min(pm, la.phase_margin if la.stable else 0.0)
    return gm, pm


#: The warnings of each thread's runs (see :func:`_recording`): a list while a scorer runs.
_LOG = threading.local()


def _show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
          file: Any = None, line: str | None = None) -> None:  # fmt: skip
    log = getattr(_LOG, "messages", None)
    if log is None:  # not a scorer's run: as Python shows it
        warnings._showwarning_orig(message, category, filename, lineno, file, line)  # type: ignore[attr-defined]
    else:
        log.append(str(message))


@contextmanager
def _recording() -> Iterator[None]:
    """Record the GimbalWarnings of the scorers' runs, each thread's in its own list
    (``warnings.catch_warnings`` is process-wide: the runs of a population share it), rather
    than issue them."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", GimbalWarning)
        warnings.showwarning = _show
        yield


class _Scorer:
    """Runs a controller on the tuning hands and scores it (common random numbers)."""

    def __init__(self, params: GimbalParams, motors: object, bases: list[PrescribedBase],
                 q0: FloatArray, t_end: float, threads: int | None):  # fmt: skip
        self.params, self.motors, self.bases, self.q0 = params, motors, bases, q0
        self.t_end, self.threads = t_end, threads
        self.start = np.tile(q0, (len(bases), 1))

    def figures(self, controller: Controller, margins: tuple[float, float],
                threads: int | None = None) -> Figures:  # fmt: skip
        """The figures of ``controller`` (``threads``: the batch's, default the scorer's)."""
        caught: list[str] = []
        _LOG.messages = caught
        try:
            if warnings.showwarning is _show:
                r = self._run(controller, threads)
            else:
                with _recording():
                    r = self._run(controller, threads)
        finally:
            _LOG.messages = None
        ok = r.ok
        # The core's column: each run's RMS over its steps of the error from the controller's
        # own target (simulate's attitude_error), rad.
        err = np.degrees(r["attitude_error_rms"])
        err = np.where(ok & np.isfinite(err), err, math.inf)
        sat = max(float(np.percentile(np.where(ok, r[f"saturated_time_{j}"], self.t_end), 95))
                  for j in _JOINTS) / self.t_end * 100.0  # fmt: skip
        power = float(np.percentile(np.where(ok, r["power_mean"], math.inf), 95))
        return Figures(jitter=float(np.percentile(err, 95)), jitter_median=float(np.median(err)),
                       saturated=sat, power=power, gain_margin=margins[0],
                       phase_margin=margins[1], failed=int((~ok).sum()),
                       warnings=tuple(caught))  # fmt: skip

    def _run(self, controller: Controller, threads: int | None) -> Any:
        return run_batch(self.params, self.start, base=self.bases, t_end=self.t_end,
                         motors=self.motors,
                         controller=controller,
                         threads=self.threads if threads is None else threads)  # fmt: skip


def _lanes(n: int, cores: int, pool: ThreadPoolExecutor | None,
           job: Callable[[int, int | None], None]) -> None:  # fmt: skip
    """``job(i, threads)`` for i in 0..n-1, on ``pool``'s threads and the calling one at once
    (the core runs a batch without the GIL, so one lane's batch overlaps another's Python),
    ``cores`` shared among the lanes (``threads``: each batch's; None: one lane, the scorer's
    own). A sample's run does not depend on its batch's threads: the figures are the same. The
    calling thread takes jobs too, so that Ctrl-C stops its batch at once
    (MonteCarloInterrupted) and the other lanes take no more."""
    lanes = max(1, min(n, cores)) if pool is not None else 1  # (pool: at least lanes - 1)
    per = None if lanes == 1 else max(1, cores // lanes)
    queue = iter(range(n))
    lock = threading.Lock()
    stop = threading.Event()

    def work() -> None:
        while not stop.is_set():
            with lock:
                i = next(queue, None)
            if i is None:
                return
            job(i, per)

    others = [pool.submit(work) for _ in range(lanes - 1)] if pool is not None else []
    try:
        work()
        for f in others:
            f.result()
    except BaseException:
        stop.set()  # a batch under way on another lane finishes on its own, its figures dropped
        raise


def simplebgc_baseline(params: GimbalParams, motors: object, controller: Controller,
                       q: ArrayLike = START_POSE, *, step: float = 1.25) -> Controller:
    """SimpleBGC's manual tuning: raise P (``kp``, by ``step`` at a time, the other gains as
    they are) until the loop rings (:func:`analyze` finds it unstable at ``q``), then back off
    by half."""
    kp0 = np.array(controller.gains("kp"))  # type: ignore[attr-defined]
    if not np.all(kp0 > 0):
        raise InvalidParameterError("simplebgc_baseline: the controller needs kp > 0 to raise")
    one = isinstance(controller.kp, float)  # type: ignore[attr-defined]

    def at(f: float) -> Controller:  # P raised by f on every axis, the axes' ratios kept
        return replace(cast(Any, controller), kp=float(kp0[0] * f) if one
                       else tuple(float(x) for x in kp0 * f))  # fmt: skip

    f = 1.0
    for _ in range(200):
        if not analyze(params, motors, at(f), q).stable:
            return at(0.5 * f)
        f *= step
    kp = float(np.max(kp0) * f)
    raise InvalidParameterError(
        f"simplebgc_baseline: the loop did not ring up to kp = {kp:.3g}: it has no gain limit"
    )


def _tunable(controller: object) -> AttitudeController:
    """``controller`` if :func:`tune` can tune it (an AttitudeController holding or following)."""
    if not isinstance(controller, AttitudeController):
        raise InvalidParameterError(
            "tune: controller must be a control.AttitudeController (the camera's attitude is "
            f"what the jitter measures), got {short(controller)}"
        )
    if controller.target == "point":
        raise InvalidParameterError(
            "tune: a 'point' target moves by design; tune a 'hold' or 'follow' controller"
        )
    return controller


def _pose(what: str, p: object) -> FloatArray:
    return array(what, p, shape=(3,), finite=True, expected="three angles (rho, phi, psi)")


def _poses(poses: object) -> list[FloatArray]:
    if not isinstance(poses, Sequence) or isinstance(poses, str):
        raise InvalidParameterError(f"poses = {short(poses)}: expected a sequence of poses "
                                    "(rho, phi, psi), rad")  # fmt: skip
    return [_pose(f"poses[{i}]", p) for i, p in enumerate(poses)]


#: The one rule of each of :func:`tune`'s numbers (the API's and a [tune] table's): the value
#: checked and converted, or InvalidParameterError naming it.
_RULES: dict[str, Callable[[Any], Any]] = {
    "n": lambda x: count("n", x, lo=1),
    "seed": lambda x: count("seed", x, hi=2**63 - 2),
    "fresh_seed": lambda x: count("fresh_seed", x, hi=2**63 - 1),
    "iterations": lambda x: count("iterations", x, lo=1),
    "popsize": lambda x: count("popsize", x, lo=2),
    "threads": lambda x: count("threads", x, lo=1),
    "t_end": lambda x: real("t_end", x, lo=0.0, strict=True),
    "gain_margin": lambda x: real("gain_margin", x),
    "phase_margin": lambda x: real("phase_margin", x),
    "saturated_budget": lambda x: real("saturated_budget", x, lo=0.0),
    "power_budget": lambda x: real("power_budget", x, lo=0.0, finite=False),
    "poses": _poses,
}


def tune(
    params: GimbalParams,
    motors: object,
    controller: AttitudeController,
    *,
    free: Mapping[str, tuple[float, float]],
    n: int = 200,
    seed: int = 0,
    fresh_seed: int | None = None,
    iterations: int = 40,
    popsize: int | None = None,
    hands_model: DisturbanceModel | None = None,
    q0: Sequence[float] = START_POSE,
    t_end: float = 1.5,
    poses: Sequence[Sequence[float]] = (),
    spread: Sequence[object] = (),
    gain_margin: float = GAIN_MARGIN,
    phase_margin: float = PHASE_MARGIN,
    saturated_budget: float = 1.0,
    power_budget: float = math.inf,
    threads: int | None = None,
    progress: bool = False,
) -> TuneResult:
    """Choose ``controller``'s ``free`` gains (``{name: (low, high)}``) to minimise the p95 over
    ``n`` hands of the RMS attitude error from its target (see the module's docstring).

    Parameters
    ----------
    params, motors, controller : the design as :func:`gimbal_rs.simulate` takes it (an
        AttitudeController, "hold" or "follow"; the free gains are its numbers: kp, ki, kd,
        follow_tau, and the signal chain's follow_deadband, follow_expo, follow_speed,
        slew_limit). ``kp`` (``ki``, ``kd``) sets one gain about every camera axis (a gain
        given per axis then becomes one); ``kp.pitch``, ``kp.roll``, ``kp.yaw`` (and ki's,
        kd's) tune one axis each, the others kept; the filters the controller has tune by
        ``gyro_lowpass.cutoff`` (``.q``), ``dterm_lowpass.cutoff`` (``.q``) and
        ``notches.<k>.centre`` (``.width``).
    n, seed : the tuning hands (:func:`hands` of ``hands_model``, default the Monte Carlo
        default); ``fresh_seed`` (default ``seed + 1``) the fresh hands of the figures.
    iterations, popsize : CMA-ES generations and candidates per generation (default cma's,
        4 + 3 ln(dimension)); the search is seeded by ``seed``: the same seed, the same tune.
    q0, t_end : every run's start pose (rad, at rest) and length (s).
    poses : more poses (rad) at which the margins are checked, besides ``q0``.
    spread : more designs, each a GimbalParams or a (GimbalParams, motors) pair (payload,
        balance, motor constants), whose margins are checked at every pose.
    gain_margin, phase_margin : the least margins (dB, deg).
    saturated_budget : the most p95 time saturated of any motor, % of the run.
    power_budget : the most p95 mean electrical power, W.
    threads : the cores the search uses (default all of them): a generation's candidates run at
        once, one lane per core (the core runs a batch without the GIL; each batch on
        ``threads // lanes`` threads). A sample's run does not depend on its batch's threads:
        the tune is the same for any ``threads``.
    progress : a progress bar over the generations.

    Ctrl-C stops the search and returns the best so far (``interrupted`` True).
    """
    cma = optional("cma", "gimbal_rs.control.tune")
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(f"tune: params must be a GimbalParams, got {short(params)}")
    bounds = _free(_tunable(controller), free)
    n, seed, iterations = _RULES["n"](n), _RULES["seed"](seed), _RULES["iterations"](iterations)
    fresh_seed = seed + 1 if fresh_seed is None else _RULES["fresh_seed"](fresh_seed)
    threads = None if threads is None else _RULES["threads"](threads)
    popsize = None if popsize is None else _RULES["popsize"](popsize)
    t_end = _RULES["t_end"](t_end)
    gain_margin, phase_margin = _RULES["gain_margin"](gain_margin), \
        _RULES["phase_margin"](phase_margin)  # fmt: skip
    saturated_budget = _RULES["saturated_budget"](saturated_budget)
    power_budget = _RULES["power_budget"](power_budget)
    start = _pose("q0", q0)
    grid = [start, *_RULES["poses"](poses)]
    designs = _designs(params, motors, spread)
    model = DisturbanceModel.default() if hands_model is None else hands_model
    scorer = _Scorer(params, motors, hands(model, n, seed), start, t_end, threads)
    names = list(bounds)
    lo = np.log([bounds[k][0] for k in names])
    hi = np.log([bounds[k][1] for k in names])
    x0 = np.clip(np.log(np.maximum([_gain(controller, k) for k in names], 1e-300)), lo, hi)
    # the search runs on the unit cube of the log-gains (CMA-ES needs two dimensions or
    # more: one free gain gets a second coordinate that nothing reads)
    u0 = (x0 - lo) / (hi - lo)
    if len(names) == 1:
        u0 = np.append(u0, 0.5)

    def gains_of(u: FloatArray) -> dict[str, float]:
        return {k: float(np.exp(lo[i] + (hi[i] - lo[i]) * u[i])) for i, k in enumerate(names)}

    candidates: list[Candidate] = []
    # a candidate's margins (analyze over the poses and designs), by its gains: the fresh
    # figures' tuned and initial controllers were candidates
    known: dict[tuple[float, ...], tuple[float, float]] = {}

    def margins(c: Controller) -> tuple[float, float]:
        key = tuple(_gain(c, k) for k in names)
        if key not in known:
            known[key] = _margins(designs, c, grid)
        return known[key]

    def evaluate(g: dict[str, float], threads: int | None) -> tuple[float, Candidate]:
        c = _with(controller, g)
        gm, pm = margins(c)
        miss = max(gain_margin - gm, 0.0) / 6.0 + max(phase_margin - pm, 0.0) / 45.0
        if miss > 0:
            fig = Figures(math.inf, math.inf, math.nan, math.nan, gm, pm, 0)
            cand = Candidate(g, fig, False)
            return 1e6 * (1.0 + min(miss, 1e3)), cand
        fig = scorer.figures(c, (gm, pm), threads)
        over = max(fig.saturated - saturated_budget, 0.0) / max(saturated_budget, 1.0) + (
            max(fig.power - power_budget, 0.0) / power_budget if math.isfinite(power_budget)
            else 0.0)  # fmt: skip
        feasible = over == 0 and fig.failed == 0 and math.isfinite(fig.jitter)
        score = fig.jitter if feasible else 1e3 * (1.0 + min(over, 1e3))
        return score, Candidate(g, fig, feasible)

    opts = {"seed": seed % (2**32 - 1) + 1, "bounds": [0.0, 1.0], "verbose": -9,
            "maxiter": iterations, "tolfun": 0.0, "tolx": 1e-12}  # fmt: skip
    if popsize is not None:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(u0), 0.25, opts)
    bar = _Progress(iterations, "tune", unit="generation") if progress else None
    interrupted = False
    done = 0
    # a generation's candidates run at once, one lane per core (see _lanes)
    cores = threads if threads is not None else os.cpu_count() or 1
    pool = ThreadPoolExecutor(max(min(cores, es.popsize) - 1, 1), "gimbal-rs-tune")

    def generation(gs: list[dict[str, float]]) -> list[float]:
        out: list[tuple[float, Candidate] | None] = [None] * len(gs)

        def job(i: int, per: int | None) -> None:
            out[i] = evaluate(gs[i], per)

        try:
            _lanes(len(gs), cores, pool, job)
        finally:  # interrupted: the candidates finished so far, in order
            candidates.extend(x[1] for x in out if x is not None)
        return [x[0] for x in out if x is not None]
    try:
        with _recording():
            if bar is not None:
                bar(0)
            # the initial controller first: the search never returns worse than it
            candidates.append(evaluate(gains_of(u0), None)[1])
            while done < iterations and not es.stop():
                us = es.ask()
                es.tell(us, generation([gains_of(np.asarray(u)) for u in us]))
                done += 1
                if bar is not None:
                    bar(done)
    except (KeyboardInterrupt, MonteCarloInterrupted):
        interrupted = True
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        if bar is not None:
            bar.close()
    feas = [c for c in candidates if c.feasible]
    best = min(feas, key=lambda c: c.figures.jitter) if feas else None
    tuned = controller if best is None else _with(controller, best.gains)
    baseline = simplebgc_baseline(params, motors, controller, start)
    fresh_scorer = _Scorer(params, motors, hands(model, n, fresh_seed), start, t_end, threads)
    compare = (("tuned", tuned), ("initial", controller), ("baseline", baseline))
    figs: list[Figures | None] = [None] * len(compare)

    def fresh_job(i: int, per: int | None) -> None:
        figs[i] = fresh_scorer.figures(compare[i][1], margins(compare[i][1]), per)

    pool = ThreadPoolExecutor(max(min(cores, len(compare)) - 1, 1), "gimbal-rs-tune")
    try:
        with _recording():
            _lanes(len(compare), cores, pool, fresh_job)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    fresh = {label: f for (label, _), f in zip(compare, figs, strict=True)
             if f is not None}  # (every one: _lanes raised otherwise)  # fmt: skip
    return TuneResult(
        controller=tuned,
        gains={k: _gain(tuned, k) for k in names},
        feasible=best is not None,
        fresh=fresh,
        candidates=tuple(candidates),
        pareto=_pareto(feas),
        baseline=baseline,
        iterations=done,
        interrupted=interrupted,
        seed=seed,
        fresh_seed=fresh_seed,
        meta={"initial": controller, "free": bounds, "n": n, "t_end": t_end,
              "poses": [list(p) for p in grid],
              "designs": len(designs), "gain_margin": gain_margin,
              "phase_margin": phase_margin, "saturated_budget": saturated_budget,
              "power_budget": power_budget},  # fmt: skip
    )


def _pareto(feas: Sequence[Candidate]) -> tuple[Candidate, ...]:
    out: list[Candidate] = []
    for c in sorted(feas, key=lambda c: (c.figures.power, c.figures.jitter)):
        if not out or c.figures.jitter < out[-1].figures.jitter:
            out.append(c)
    return tuple(out)


# --------------------------------------------------------------------------------------------
# A tune file (gimbal-rs tune FILE)
# --------------------------------------------------------------------------------------------
#: The keys of a tune file's ``[tune]`` table besides ``scenario``, ``variant`` and ``free``:
#: :func:`tune`'s keyword arguments (``q0`` and ``poses`` in the file's ``angle_unit``;
#: ``spread`` an array of ``{params = {...}, motors = {...}}``, each the variant's design with
#: those parameters and motor numbers changed).
TUNE_KEYS = ("n", "seed", "fresh_seed", "iterations", "popsize", "t_end", "poses", "spread",
             "gain_margin", "phase_margin", "saturated_budget", "power_budget")  # fmt: skip
#: The keys of a ``spread`` item.
SPREAD_KEYS = ("params", "motors")


def options(v: Validator, key: str, t: Mapping[str, Any], controller: object,
            params: Mapping[str, Any] | None = None,
            motors: Sequence[Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """:func:`tune`'s keyword arguments from a ``[tune]`` table ``t`` at ``key`` (a tune file's
    or a study file's; the caller checks the table's other keys): ``free`` and any of
    :data:`TUNE_KEYS`, each value under the rule :func:`tune` applies to it (``poses`` in the
    file's angle unit, ``v.unit``), for ``controller`` (the variant's); ``params`` (the
    variant's resolved ``[params]`` table) and ``motors`` (its motors) are what a ``spread``
    item changes. An error is a ScenarioError naming the file and the key."""
    from ..studies.schema import ScenarioError

    def checked(k: str, rule: Callable[[Any], Any], x: object) -> Any:
        try:
            return rule(x)
        except ScenarioError:
            raise
        except InvalidParameterError as e:
            raise v.error(f"{key}.{k}" if k else key, str(e)) from None

    if "free" not in t:
        raise v.missing(f"{key}.free", "a [tune] table needs free = { kp = [low, high], ... }, "
                                       "the gains to tune and their bounds")  # fmt: skip
    ctl = checked("", _tunable, controller)
    out: dict[str, Any] = {"free": checked("free", lambda x: _free(ctl, x),
                                           v.table(f"{key}.free", t["free"]))}  # fmt: skip
    for k in TUNE_KEYS:
        if k in t and k != "spread":
            out[k] = checked(k, _RULES[k], t[k])
    if "poses" in out:
        out["poses"] = [tuple(float(a) * v.unit for a in p) for p in out["poses"]]
        # a file's angles beyond a full turn without an angle_unit line: likely degrees
        turn = getattr(v, "within_a_turn", None)
        if turn is not None:
            for i, p in enumerate(out["poses"]):
                for j, a in enumerate(p):
                    turn(f"{key}.poses[{i}][{j}]", a)
    if "spread" in t:
        out["spread"] = _spread(v, f"{key}.spread", t["spread"], params or {}, motors)
    return out


def _spread(v: Validator, key: str, raw: object, params: Mapping[str, Any],
            motors: Sequence[Any] | None) -> list[tuple[GimbalParams, object]]:  # fmt: skip
    """A ``spread`` array: each item the variant's design (its resolved ``params`` table and
    its ``motors``) with ``params = {...}`` (keys of ``[params]`` but ``preset``) and
    ``motors = {...}`` (keys of ``[motors]`` but ``enabled``, on every joint) changed."""
    from ..studies import sections
    from . import config as control_config

    if not isinstance(raw, list) or not raw:
        raise v.fail(key, "a non-empty array of tables {params = {...}, motors = {...}} (the "
                          "designs whose margins the tune keeps too)", raw)  # fmt: skip
    motor_keys = [k for k in control_config.MOTOR_KEYS if k != "enabled"]
    out: list[tuple[GimbalParams, object]] = []
    for i, item in enumerate(raw):
        k = f"{key}[{i}]"
        item = v.table(k, item)
        v.check_keys(k, item, SPREAD_KEYS)
        if not item:
            raise v.error(k, "give params = {...} and/or motors = {...}: what this design "
                             "changes")  # fmt: skip
        over = v.table(f"{k}.params", item.get("params", {}))
        if "preset" in over:
            raise v.error(f"{k}.params.preset", "a spread design changes the variant's "
                                                "parameters; it takes no preset")  # fmt: skip
        p, _ = sections.params(v, f"{k}.params", {**params, **over})
        ms: object = motors
        mo = v.table(f"{k}.motors", item.get("motors", {}))
        if mo:
            v.check_keys(f"{k}.motors", mo, motor_keys)
            if not motors or all(m is None for m in motors):
                raise v.error(f"{k}.motors", "the variant has no motors to change")
            kw = {n: control_config._motor_number(v, f"{k}.motors.{n}", x, n)
                  for n, x in mo.items()}  # fmt: skip
            try:
                ms = [None if m is None else replace(m, **kw) for m in motors]
            except InvalidParameterError as e:
                raise v.error(f"{k}.motors", str(e)) from None
        out.append((p, ms))
    return out


def load_tune(
    path: str | os.PathLike[str],
) -> tuple[GimbalParams, object, AttitudeController, dict[str, Any]]:
    """The design and :func:`tune`'s arguments of a tune file: TOML with an optional top-level
    ``angle_unit`` ("rad", default, or "deg") and a ``[tune]`` table: ``scenario`` (a shipped
    scenario's name or a scenario file, relative to the tune file; default "stabilised"),
    ``variant`` (its label; default the first with an attitude controller), ``free``
    (``{gain = [low, high]}``) and any of :data:`TUNE_KEYS` (:func:`options`). The run's start
    pose is the variant's initial pose."""
    from pathlib import Path

    from .._files import MAX_CONFIG_BYTES, read_text
    from ..studies import loader, schema

    p = Path(path)
    try:
        text = read_text(p, MAX_CONFIG_BYTES)
    except FileNotFoundError:
        raise InvalidParameterError(f"{path}: no such tune file") from None
    except (OSError, UnicodeDecodeError) as e:
        why = e.strerror if isinstance(e, OSError) and e.strerror else e
        raise InvalidParameterError(f"{path}: cannot read the tune file: {why}") from None
    doc = schema.parse(text, str(path))
    top = set(doc) - {"angle_unit", "tune"}
    if top or not isinstance(doc.get("tune"), dict):
        raise InvalidParameterError(
            f"{path}: a tune file holds a [tune] table (and optionally angle_unit)"
            + (f"; unknown keys {sorted(top)}" if top else "")
        )
    v = loader._Loader(str(path), p.parent)  # a scenario file's rules, its angles' too
    unit = v.string("angle_unit", doc.get("angle_unit", "rad"), ("rad", "deg"))
    v.unit = math.pi / 180.0 if unit == "deg" else 1.0
    v.unit_given = "angle_unit" in doc
    t = doc["tune"]
    v.check_keys("tune", t, ("scenario", "variant", "free", *TUNE_KEYS))
    name = v.string("tune.scenario", t.get("scenario", "stabilised"))
    near = p.parent / name
    sc = loader.load(near if name.endswith(".toml") and near.exists() else name)
    label = v.string("tune.variant", t["variant"]) if "variant" in t else None
    vs = [x for x in sc.variants if isinstance(x.controller, AttitudeController)
          and (label is None or x.label == label)]  # fmt: skip
    if not vs:
        raise v.error(
            "tune.variant",
            f"scenario {name!r} has no variant "
            + (f"labelled {label!r} " if label is not None else "")
            + "with an attitude controller; its variants: "
            + ", ".join(repr(x.label) for x in sc.variants),
        )
    var = vs[0]
    kw = options(v, "tune", t, var.controller, var.config["params"], var.motors)
    kw["q0"] = tuple(float(x) for x in var.q0[:3])
    return var.params, var.motors, var.controller, kw
