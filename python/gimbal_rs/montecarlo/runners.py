"""Running a study's samples in chunks: locally, or on the workers of a Dask cluster."""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import CancelledError
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .. import _core
from .._validate import short
from ..errors import ClusterError, GimbalError, InvalidParameterError
from ._spec import STATUS

if TYPE_CHECKING:
    from .._core import _McResult


def _run_chunk(
    spec: dict[str, Any], seed: int, start: int, stop: int, threads: int | None
) -> _McResult:
    """One chunk on a Dask worker (module-level so that it pickles by reference)."""
    from gimbal_rs import _core as core

    return core.mc_study(spec, seed, start, stop, threads=threads)


def _run_local(
    spec: dict[str, Any],
    seed: int,
    start: int,
    n: int,
    threads: int | None,
    chunk_size: int | None,
    cb: Callable[[int, int], object] | None,
) -> _McResult:
    size = n if not chunk_size else max(1, int(chunk_size))
    parts: list[_McResult] = []
    done = 0
    for lo in range(start, start + max(n, 1), max(size, 1)):
        hi = min(lo + size, start + n)
        base = done

        def report(k: int, _total: int, base: int = base) -> None:
            if cb is not None:
                cb(base + k, n)

        part = _core.mc_study(spec, seed, lo, hi, threads=threads, progress=report)
        parts.append(part)
        done += hi - lo
        if part["interrupted"]:
            # Keep the finished samples; mark the chunks never started as not run.
            if hi < start + n:
                parts.append(_not_run(spec, seed, hi, start + n))
            break
    return _merge(parts)


def _not_run(
    spec: dict[str, Any], seed: int, lo: int, hi: int, why: str = "the batch was interrupted"
) -> _McResult:
    """The rows of samples ``lo .. hi`` that never started (a batch interrupted before them).

    Every array is shaped as the core's own result of no samples, so a row has exactly the
    columns a finished sample has (the drawn parameters and the drawn motor and controller
    numbers alike, the trajectories when recorded) and the parts always concatenate."""
    k = hi - lo
    empty = cast("dict[str, Any]", _core.mc_study(spec, seed, lo, lo, threads=1))
    fill = {"index": 0, "status": STATUS["not_run"], "nfev": 0, "n_accepted": 0,
            "n_rejected": 0, "message_code": 0, "n_impacts": 0}  # fmt: skip
    out: dict[str, Any] = dict(empty)
    for key, a in empty.items():
        if isinstance(a, np.ndarray):
            out[key] = np.full((k, *a.shape[1:]), fill.get(key, np.nan), dtype=a.dtype)
    out["index"] = np.arange(lo, hi, dtype=empty["index"].dtype)
    out["messages"] = [f"not run: {why}"]
    out["interrupted"] = True
    return cast("_McResult", out)


def _run_dask(
    client: Any,
    spec: dict[str, Any],
    seed: int,
    start: int,
    n: int,
    threads: int | None,
    chunk_size: int | None,
    cb: Callable[[int, int], object] | None,
) -> _McResult:
    from distributed import as_completed

    if not all(callable(getattr(client, a, None)) for a in ("submit", "scheduler_info", "cancel")):
        raise InvalidParameterError(
            f"client = {short(client)}: expected a dask.distributed.Client (or None to run "
            "locally)"
        )
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
    except Exception as e:  # noqa: BLE001 - a closed client or a lost scheduler
        raise _cluster_error(e, None, 0, n, _not_run(spec, seed, start, start + n,
                                                     "the Dask cluster was not reachable")) from e
    size = int(chunk_size) if chunk_size else max(1, math.ceil(n / (4 * workers)))
    bounds = [(lo, min(lo + size, start + n)) for lo in range(start, start + n, size)]
    if not bounds:
        return _core.mc_study(spec, seed, start, start, threads=1)
    parts: list[_McResult | None] = [None] * len(bounds)
    futures: list[Any] = []
    done = 0

    def rest(why: str) -> _McResult:
        """The finished chunks, the others as not run."""
        try:
            client.cancel(futures)
        except Exception:  # noqa: BLE001, S110 - best effort: the cluster may be gone
            pass
        for k, (lo, hi) in enumerate(bounds):
            if parts[k] is None:
                parts[k] = _not_run(spec, seed, lo, hi, why)
        return _merge([p for p in parts if p is not None])

    failed: tuple[Exception, tuple[int, int] | None] | None = None
    try:
        futures = [client.submit(_run_chunk, spec, seed, lo, hi, threads or 1, pure=False)
                   for lo, hi in bounds]  # fmt: skip
        order = {f.key: k for k, f in enumerate(futures)}
        for fut in as_completed(futures):
            k = order[fut.key]
            try:
                parts[k] = fut.result()
            except (GimbalError, MemoryError):
                raise  # the core's own refusal, raised on the worker: already typed
            except Exception as e:  # noqa: BLE001 - every other failure is the cluster's
                failed = (e, bounds[k])
                break
            done += bounds[k][1] - bounds[k][0]
            if cb is not None:
                cb(done, n)
    except KeyboardInterrupt:
        return rest("the batch was interrupted")
    except (GimbalError, MemoryError):
        raise
    except Exception as e:  # noqa: BLE001 - submitting, or waiting on, a lost cluster
        failed = (e, None)
    if failed is not None:
        err, chunk = failed
        raise _cluster_error(err, chunk, done, n, rest("a Dask worker failed")) from err
    return _merge([p for p in parts if p is not None])


def _cluster_error(
    e: Exception, chunk: tuple[int, int] | None, done: int, n: int, raw: _McResult
) -> ClusterError:
    """A Dask failure as a ClusterError that says what happened and what to do; ``raw`` (the
    finished samples, the others not run) becomes its ``result``."""
    what = f"{type(e).__module__}.{type(e).__name__}: {e}"
    if type(e).__name__ == "KilledWorker":
        why = (
            "the task killed every worker it was given (the scheduler's allowed-failures): "
            "usually a worker out of memory, or workers shut down or restarted; give the "
            "workers more memory or pass a smaller chunk_size"
        )
    elif isinstance(e, (CancelledError, OSError, TimeoutError)):
        why = (
            "the client lost its cluster (the client or the scheduler closed, or the "
            "connection dropped); reconnect and run the missing samples again"
        )
    else:
        why = (
            "a worker could not run the chunk: every worker needs the same gimbal_rs "
            "(and numpy) installed as this client"
        )
    where = "the Dask cluster" if chunk is None else f"samples {chunk[0]} .. {chunk[1] - 1}"
    return ClusterError(
        f"monte_carlo on a Dask cluster: {where} failed ({what}); {why}. "
        f"{done} of {n} samples had finished: they are in this error's .result (status "
        "'not_run' for the others; sample i depends only on the seed and i, so a run with "
        "start=i gives the same numbers)",
        raw,
    )


def _merge(parts: list[_McResult]) -> _McResult:
    if len(parts) == 1:
        return parts[0]
    ps = [cast("dict[str, Any]", p) for p in parts]
    out: dict[str, Any] = {}
    for k in (
        "index",
        "status",
        "t_final",
        "nfev",
        "n_accepted",
        "n_rejected",
        "t_event",
        "n_impacts",
        "energy_lost",
        "stats",
        "q0",
        "qd0",
        "drawn",
    ):
        out[k] = np.concatenate([p[k] for p in ps], axis=0)
    # One list of distinct messages; each part's codes shifted to its place in it.
    offsets = np.cumsum([0] + [len(p["messages"]) for p in ps[:-1]])
    out["message_code"] = np.concatenate(
        [np.asarray(p["message_code"]) + np.uint32(o) for p, o in zip(ps, offsets, strict=True)]
    )
    out["messages"] = [m for p in ps for m in p["messages"]]
    tr = [p["trajectory"] for p in ps]
    out["trajectory"] = None if any(t is None for t in tr) else np.concatenate(tr, axis=0)
    out["stat_names"] = ps[0]["stat_names"]
    out["trajectory_names"] = ps[0]["trajectory_names"]
    out["interrupted"] = any(p["interrupted"] for p in ps)
    return cast("_McResult", out)
