"""The entry points: :func:`monte_carlo` (a hand-held study) and :func:`run_batch` (fully
specified samples)."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._validate import array, count, real, short
from ..base import Base, FixedBase, coordinate_names
from ..control import Controller, control_spec, describe, is_control_name, study_control_spec
from ..errors import ClusterError, GimbalError, InvalidParameterError
from ..params import GimbalParams
from ..simulate import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    FloatArray,
    _check_base,
)
from ._spec import _job, events_spec
from .distributions import Distribution, as_distribution
from .hand import DisturbanceModel
from .initial import Initial
from .layout import param_index
from .metrics import warn_samples
from .progress import reporter
from .results import MonteCarloInterrupted, MonteCarloResult, _table
from .runners import _run_dask, _run_local

#: Viscous joint damping of unpowered gimbal motors, N m s/rad (see the module docs).
UNPOWERED_DAMPING = 0.002


def _resolve_damping(params: GimbalParams, damping: object) -> GimbalParams:
    if damping is None:
        return params
    if isinstance(damping, str):
        if damping != "unpowered":
            raise InvalidParameterError(
                f"damping = {damping!r}: expected 'unpowered', None, a number or 3 numbers"
            )
        if np.any(np.asarray(params.damping) != 0):
            return params
        return params.replace(damping=(UNPOWERED_DAMPING,) * 3)
    what = "'unpowered', None, a number or 3 numbers (N m s/rad)"
    d = array("damping", damping, expected=what)
    if d.shape not in ((), (1,), (3,)):
        raise InvalidParameterError(f"damping = {short(damping)}: expected {what}")
    d = np.broadcast_to(d, (3,))
    return params.replace(damping=tuple(d))


def _span_refusal(params: GimbalParams, cspec: dict[str, Any] | None,
                  t_end: float) -> InvalidParameterError | None:  # fmt: skip
    """The core's refusal of the controller's rate in ``cspec`` over a run of ``t_end`` s (its
    run start, reached by a run of one step from rest), or None: other verdicts of that trial
    run are left to the samples."""
    q0 = np.array([0.0, 0.5 * math.pi, 0.0])
    try:
        _core.simulate(params.to_array(), FixedBase().spec(), q0, np.zeros(3), 0.0,
                       float(t_end), max_steps=1, control=cspec)  # fmt: skip
    except InvalidParameterError as e:
        if "controller.rate" in str(e):
            return e
    except GimbalError:
        pass
    return None


def _support(d: Distribution) -> tuple[float | None, float]:
    """The lowest and highest value a law can draw (+-inf: unbounded that way; None: every
    value that way is > 0, the lognormal's open end at 0)."""
    a = d.args
    if d.kind == "fixed":
        return a[0], a[0]
    if d.kind == "choice":
        return min(a), max(a)
    if d.kind in ("uniform", "triangular"):
        return a[0], a[-1]
    if d.kind == "truncnormal":
        return a[2], a[3]
    if d.kind == "normal":
        return (a[0], a[0]) if a[1] == 0 else (-math.inf, math.inf)
    if d.kind == "lognormal":
        return (None, math.exp(a[0])) if a[1] == 0 else (None, math.inf)
    raise AssertionError(d.kind)  # pragma: no cover (Distribution checks its kind)


def check_control_span(
    params: GimbalParams,
    motors: object,
    controller: object,
    t_end: float,
    rate_law: object = None,
) -> None:
    """Refuse, before any sample runs, a sampled controller that no run of ``t_end`` seconds
    can hold (a rate giving more control samples than the core runs over a span): the core's
    own rule (its run start), reached by a run of one step from rest with the study's motors and
    controller, so the API, a study file (``gimbal-rs check``) and a sample refuse the same
    rate with the same message. Other verdicts of that trial run are left to the samples.

    ``rate_law``: the law of a drawn ``controller.rate`` (``vary={"controller.rate": ...}``, a
    Distribution or what :func:`as_distribution` takes), which replaces the controller's own
    rate in every sample. A sample fails on its drawn rate where the core's rule refuses it
    (not a finite rate > 0, or more samples than a run holds over ``t_end``), and the rates the
    rule refuses lie below a bound and above another: the law is refused, naming the extreme
    that fails and with the core's message, if the lowest or the highest rate it can draw
    fails. That is the law's support, not the draws of one study: which rates one study draws
    depends on its seed, start and n (the core draws them per sample), and a law that a study of
    other samples may draw from must not fail them either. So a law unbounded below (a normal)
    is always refused (it draws rates <= 0 with nonzero probability), as is one unbounded above
    (a normal, a lognormal, a truncnormal without ``high``: some draws exceed any span's
    limit); the message says to bound it (truncnormal with low and high, uniform, triangular,
    choice)."""
    if not isinstance(controller, Controller):
        return
    if rate_law is None:
        if getattr(controller, "rate", None) is None:
            return
        err = _span_refusal(params, control_spec(motors, controller), t_end)
        if err is not None:
            raise err
        return
    d = as_distribution(rate_law, "vary.controller.rate")
    cspec = control_spec(motors, controller)
    assert cspec is not None and isinstance(cspec["controller"], dict)
    low, high = _support(d)
    law = f"{d.kind}({', '.join(f'{k}={v:g}' for k, v in d.to_dict().items() if k != 'dist')})" \
        if d.kind != "choice" else f"choice({', '.join(f'{v:g}' for v in d.args)})"  # fmt: skip
    for side, x in (("lowest", low), ("highest", high)):
        if x is None:
            continue
        if math.isinf(x):  # the core's rule at the farthest finite rate that way
            where = (f"the {d.kind} law is unbounded {'below' if x < 0 else 'above'}, so some "
                     "samples draw a rate no run can hold")  # fmt: skip
            fix = ("; bound the law (truncnormal with low and high, uniform, triangular or "
                   "choice)")  # fmt: skip
            x = math.copysign(sys.float_info.max, x)
        else:
            which = "its rate" if low == high else f"its {side} rate"
            where = f"{which}, {x:g} Hz, fails every sample that draws it"
            fix = ""
        err = _span_refusal(params, {**cspec, "controller": {**cspec["controller"], "rate": x}},
                            t_end)  # fmt: skip
        if err is not None:
            raise InvalidParameterError(f"vary.controller.rate = {law}: {where}: {err}{fix}")


def monte_carlo(
    params: GimbalParams,
    n: int,
    *,
    seed: int = 0,
    disturbance: DisturbanceModel | None = None,
    vary: Mapping[str, object] | None = None,
    initial: Initial | None = None,
    damping: object = "unpowered",
    motors: object = None,
    controller: object = None,
    events: object = None,
    joint_stops: object = None,
    t_end: float = 5.0,
    t_eval: ArrayLike | None = None,
    stats_at: str = "steps",
    trajectories: bool = False,
    rtol: float = DEFAULT_RTOL,
    atol: float | ArrayLike = DEFAULT_ATOL,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = DEFAULT_MAX_STEPS,
    method: str = DEFAULT_METHOD,
    engine: str = "lanes",
    start: int = 0,
    threads: int | None = None,
    chunk_size: int | None = None,
    client: Any = None,
    progress: bool | Callable[[int, int], object] = False,
    label: str = "monte carlo",
) -> MonteCarloResult:
    """Run samples ``start .. start + n`` of a hand-held study in the Rust core, in parallel.

    Parameters
    ----------
    params : nominal GimbalParams of the design.
    n : number of samples.
    seed : the study's seed; sample i depends only on (seed, i).
    disturbance : the hand's motion (default :meth:`DisturbanceModel.default`).
    vary : {parameter name: distribution} (see :func:`param_index` for names), e.g.
        ``{"mc": normal(0.8, 0.05), "camera_offset[0]": uniform(-0.005, 0.005)}``; with
        ``motors``/``controller`` also their numbers (``"motors.torque_limit"``,
        ``"motors.phi.kt"``, ``"controller.kp"``, ``"controller.noise.gyro"``, ...; see
        :data:`gimbal_rs.control.CONTROL_VARY_NAMES`).
    initial : how each sample starts (default: at rest in its equilibrium).
    damping : ``"unpowered"`` (default: :data:`UNPOWERED_DAMPING` on every joint, unless
        ``params`` has damping of its own), ``None`` (``params`` as given), or values.
    motors, controller : as in :func:`gimbal_rs.simulate` (``gimbal_rs.control``), for every
        sample: a controller sampled at its ``rate`` or continuous (``rate=None``, integral
        action and follow mode included), not a Python callable; each sample gives simulate's
        numbers bit for bit. Each sample's sensor noise has its own stream (from ``seed``, the
        sample and the noise's seed).
    events, joint_stops : as in :func:`gimbal_rs.simulate`, for every sample: built-in events
        of :mod:`gimbal_rs.events` (a Python function is refused) and ``JointStop`` limits. A
        terminal event ends a sample with status 1 (``STATUS["event"]``, a success); the table
        gains ``t_event`` (its first event's time, NaN where none fired) with events, and
        ``n_impacts`` and ``energy_lost`` (J) with joint stops. Such samples, and those of a
        continuous controller with integrators or follow mode, run in simulate's own driver,
        one per core at a time.
    t_end : duration of each run, s.
    t_eval : (m,) output times; needed for ``trajectories`` and ``stats_at="t_eval"``.
    stats_at : ``"steps"`` (every accepted step, free) or ``"t_eval"``.
    trajectories : also return (n, m, 16) trajectories at ``t_eval``.
    rtol, atol, first_step, max_step, max_steps : integrator options, as in :func:`simulate`.
    method : ``"RK45"`` (default) or ``"DOP853"``, as in :func:`simulate`: each sample takes
        the steps ``simulate(..., method=method)`` takes and gives its numbers bit for bit
        (DOP853's 7th-order dense output serves ``t_eval``, 3 more evaluations for each step
        holding an output time).
    engine : ``"lanes"`` (default): samples stepped side by side in SIMD lanes, 8 at a time,
        each with its own step size (AVX-512 or AVX2 where the CPU has them, chosen at run
        time; the same numbers on any CPU). ``"scalar"``: one sample at a time, for comparison.
        Both follow scipy's step-size control for ``method``; their results agree to the
        tolerances (their sines differ in the last bit, so chaotic samples part ways over long
        runs).
    threads : rayon threads, an integer from 1 to 4 per CPU (default: all cores; per task on a
        Dask cluster, default 1).
    chunk_size : samples per core call (default: all at once locally; about 4 chunks per
        worker on Dask).
    client : a ``dask.distributed.Client``: run the chunks on its workers (same results).
    progress : True for a progress bar (tqdm if installed, else a stderr line), or a callable
        ``(done, total)``; raising KeyboardInterrupt from it stops the batch like Ctrl-C.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    MonteCarloInterrupted
        On Ctrl-C (within tens of milliseconds whatever n); ``.result`` keeps the finished
        samples.
    InvalidParameterError
        A bad configuration (before anything runs).
    ClusterError
        With ``client``: a Dask worker died (``KilledWorker``), the cluster was lost, or a
        worker could not run the core; ``.result`` keeps the finished samples.
    MemoryError
        The results of ``n`` samples (with trajectories, if asked) cannot be allocated: pass a
        ``chunk_size`` or fewer samples.
    """
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(f"params must be a GimbalParams, got {type(params).__name__}")
    # Sample indices are 64-bit in the core (and a batch is sized before it is allocated).
    n = count("n", n)
    seed = count("seed", seed, hi=2**64 - 1)
    start = count("start", start)
    if start >= 2**63 - n:
        raise InvalidParameterError(
            f"start = {short(start)}: expected an integer >= 0 with start + n < 2**63"
        )
    if stats_at not in ("steps", "t_eval"):
        raise InvalidParameterError(f"stats_at = {stats_at!r}: expected 'steps' or 't_eval'")
    if not 0 < real("t_end", t_end, finite=False) < math.inf:
        raise InvalidParameterError(f"t_end = {short(t_end)}: expected a duration > 0 (s)")
    params = _resolve_damping(params, damping)
    disturbance = DisturbanceModel.default() if disturbance is None else disturbance
    if not isinstance(disturbance, DisturbanceModel):
        raise InvalidParameterError("disturbance must be a DisturbanceModel")
    initial = Initial() if initial is None else initial
    if not isinstance(initial, Initial):
        raise InvalidParameterError(
            f"initial must be an Initial(mode=..., guess=..., q=..., qd=...), got {initial!r}"
        )
    if vary is not None and not isinstance(vary, Mapping):
        raise InvalidParameterError(
            f"vary = {vary!r}: expected a mapping {{parameter name: distribution}}, e.g. "
            "{'mc': normal(0.8, 0.05)}"
        )
    vary = dict(vary or {})
    for k in vary:
        if not isinstance(k, str):
            raise InvalidParameterError(
                f"vary: the key {k!r} is not a parameter name; use names such as 'mc', "
                "'camera_offset[0]' or 'Ic[2,2]'"
            )
    cvary = {k: as_distribution(v, f"vary.{k}").spec() for k, v in vary.items()
             if is_control_name(k)}  # fmt: skip
    varied = [(param_index(k), k, as_distribution(v, f"vary.{k}").spec()) for k, v in vary.items()
              if k not in cvary]  # fmt: skip
    names = [k for _, k, _ in varied] + list(cvary)
    cspec = study_control_spec(motors, controller, cvary)
    check_control_span(params, motors, controller, t_end, vary.get("controller.rate"))
    job = _job(
        t_end, t_eval, stats_at, trajectories, rtol, atol, first_step, max_step, max_steps, engine,
        method,
    )
    job.update(events_spec(events, joint_stops))
    te = None if job["t_eval"] is None else np.asarray(job["t_eval"], dtype=np.float64)
    if chunk_size is not None:
        chunk_size = count("chunk_size", chunk_size, lo=1)
    comps, rec = disturbance.spec()
    spec: dict[str, Any] = {
        "params": params.to_array().tolist(),
        "vary": varied,
        "components": comps,
        "recorded": rec,
        "initial": initial.spec(),
        "control": cspec,
        **job,
    }
    meta = {
        "label": label,
        "seed": int(seed),
        "start": int(start),
        "n": int(n),
        "params": params.to_dict(),
        "vary": {k: as_distribution(v).to_dict() for k, v in vary.items()},
        "disturbance": disturbance.to_dict(),
        "initial": {
            "mode": initial.mode,
            "guess": list(initial.guess),
            "q": [d.to_dict() for d in initial.q],
            "qd": [d.to_dict() for d in initial.qd],
        },
        **describe(motors, controller),
        "t_end": float(t_end),
        "stats_at": stats_at,
        "rtol": job["rtol"],
        "atol": job["atol"],
        "method": job["method"],
        "engine": engine,
        **{k: job[k] for k in ("events", "joint_stops") if job[k]},
        "lane_isa": _core.lane_isa(),
        "version": _core.__version__,
    }
    # Validate everything in the core before any work starts (or is sent to a cluster).
    _core.mc_validate(spec)
    bar, cb = reporter(progress, n, label)

    def result(raw: _core._McResult) -> MonteCarloResult:
        return MonteCarloResult(
            table=_table(raw, names, job),
            meta=meta,
            trajectories=raw["trajectory"],
            trajectory_names=tuple(raw["trajectory_names"]),
            t_eval=te,
            interrupted=bool(raw["interrupted"]),
        )

    try:
        if client is not None:
            raw = _run_dask(client, spec, int(seed), start, n, threads, chunk_size, cb)
        else:
            raw = _run_local(spec, int(seed), start, n, threads, chunk_size, cb)
    except ClusterError as e:
        # The finished samples, as a result (runners._cluster_error raises it with the raw batch).
        e.result = result(cast("_core._McResult", e.result))
        raise
    finally:
        if bar is not None:
            bar.close()
    res = result(raw)
    if res.interrupted:
        raise MonteCarloInterrupted(res)
    warn_samples(res, motors=cspec is not None, control=cspec, params=params.to_array())
    return res


def _states(name: str, v: object, k: int) -> FloatArray:
    """Initial states (n, k) (one row: (k,)) under the one rule for arrays."""
    what = (f"an array of shape (n, {k}), one row of {k} values "
            f"({', '.join(coordinate_names(k))}) per sample")  # fmt: skip
    a = np.atleast_2d(array(name, v, expected=what))
    if a.ndim != 2 or a.shape[1] != k:
        raise InvalidParameterError(f"{name} = {short(v)}: expected {what}")
    return a


def run_batch(
    params: GimbalParams | Sequence[GimbalParams],
    q0: ArrayLike,
    qd0: ArrayLike | None = None,
    *,
    base: Base | Sequence[Base] | None = None,
    t_end: float = 5.0,
    t_eval: ArrayLike | None = None,
    stats_at: str = "steps",
    trajectories: bool = False,
    rtol: float = DEFAULT_RTOL,
    atol: float | ArrayLike = DEFAULT_ATOL,
    first_step: float | None = None,
    max_step: float = math.inf,
    max_steps: int = DEFAULT_MAX_STEPS,
    method: str = DEFAULT_METHOD,
    engine: str = "lanes",
    motors: object = None,
    controller: object = None,
    events: object = None,
    joint_stops: object = None,
    threads: int | None = None,
    progress: bool | Callable[[int, int], object] = False,
) -> MonteCarloResult:
    """Fully specified samples on all cores: initial states ``q0``, ``qd0`` (n, k), one
    parameter set for all or one per sample, one base for all (default fixed) or one per
    sample (all with the same number of coordinates). The same statistics as
    :func:`monte_carlo`; parameters and damping are used as given; ``motors``/``controller``
    and ``events``/``joint_stops`` as in :func:`monte_carlo`, for every sample."""
    if isinstance(base, Sequence) and not isinstance(base, str):
        bases = [_check_base(b) for b in base]
        if not bases:
            raise InvalidParameterError("base: give one base, or a non-empty list of them")
    else:
        bases = [_check_base(FixedBase() if base is None else base)]
    k = bases[0].n_coords
    if any(b.n_coords != k for b in bases):
        raise InvalidParameterError(
            "base: every sample's base must have the same number of coordinates (the "
            "force-driven base has 4, the others 3); run them in separate batches"
        )
    q = _states("q0", q0, k)
    qd = np.zeros_like(q) if qd0 is None else _states("qd0", qd0, k)
    if isinstance(params, GimbalParams):
        plist = [params]
    elif isinstance(params, Sequence) and not isinstance(params, str):
        plist = list(params)
    else:
        plist = []
    if not plist or not all(isinstance(p, GimbalParams) for p in plist):
        raise InvalidParameterError(
            "params must be a GimbalParams or a non-empty sequence of them (one per sample)"
        )
    rows = np.ascontiguousarray(np.stack([p.to_array() for p in plist]))
    spec = _job(
        t_end, t_eval, stats_at, trajectories, rtol, atol, first_step, max_step, max_steps, engine,
        method,
    )
    spec.update(events_spec(events, joint_stops))
    spec["control"] = study_control_spec(motors, controller, {})
    for p in {id(p): p for p in plist}.values():
        check_control_span(p, motors, controller, t_end)
    te = None if spec["t_eval"] is None else np.asarray(spec["t_eval"], dtype=np.float64)
    bar, cb = reporter(progress, len(q), "batch")
    try:
        specs = bases[0].spec() if len(bases) == 1 else [b.spec() for b in bases]
        raw = _core.mc_batch(rows, specs, q, qd, spec, threads=threads, progress=cb)
    finally:
        if bar is not None:
            bar.close()
    res = MonteCarloResult(
        table=_table(raw, (), spec),
        meta={"label": "batch", "base": bases[0].kind},
        trajectories=raw["trajectory"],
        trajectory_names=tuple(raw["trajectory_names"]),
        t_eval=te,
        interrupted=bool(raw["interrupted"]),
    )
    if res.interrupted:
        raise MonteCarloInterrupted(res)
    warn_samples(res, motors=spec["control"] is not None, start_at_lock=False,
                 control=spec["control"], params=rows[0])
    return res
