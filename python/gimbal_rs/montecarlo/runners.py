"""Running a study's samples in chunks: locally, or on the workers of a Dask cluster."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .. import _core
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
                parts.append(_not_run(spec, hi, start + n))
            break
    return _merge(parts)


def _not_run(spec: dict[str, Any], lo: int, hi: int) -> _McResult:
    """The rows of samples ``lo .. hi`` that never started (a batch interrupted before them)."""
    k = hi - lo
    nt = len(spec["t_eval"] or ())
    names = list(_core.MC_TRAJECTORY_NAMES)
    return {
        "index": np.arange(lo, hi, dtype=np.int64),
        "status": np.full(k, STATUS["not_run"], dtype=np.int32),
        "message": ["not run: the batch was interrupted"] * k,
        "t_final": np.full(k, np.nan),
        "nfev": np.zeros(k, dtype=np.int64),
        "n_accepted": np.zeros(k, dtype=np.int64),
        "n_rejected": np.zeros(k, dtype=np.int64),
        "stats": np.full((k, len(_core.MC_STAT_NAMES)), np.nan),
        "stat_names": list(_core.MC_STAT_NAMES),
        "q0": np.full((k, 3), np.nan),
        "qd0": np.full((k, 3), np.nan),
        "drawn": np.full((k, len(spec.get("vary", ()))), np.nan),
        "trajectory": np.full((k, nt, len(names)), np.nan) if spec["record"] else None,
        "trajectory_names": names,
        "interrupted": True,
    }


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

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = int(chunk_size) if chunk_size else max(1, math.ceil(n / (4 * workers)))
    bounds = [(lo, min(lo + size, start + n)) for lo in range(start, start + n, size)]
    if not bounds:
        return _core.mc_study(spec, seed, start, start, threads=1)
    futures = [
        client.submit(_run_chunk, spec, seed, lo, hi, threads or 1, pure=False) for lo, hi in bounds
    ]
    order = {f.key: k for k, f in enumerate(futures)}
    parts: list[_McResult | None] = [None] * len(bounds)
    done = 0
    try:
        for fut in as_completed(futures):
            k = order[fut.key]
            parts[k] = fut.result()
            done += bounds[k][1] - bounds[k][0]
            if cb is not None:
                cb(done, n)
    except KeyboardInterrupt:
        client.cancel(futures)
        for k, (lo, hi) in enumerate(bounds):
            if parts[k] is None:
                parts[k] = _not_run(spec, lo, hi)
    return _merge([p for p in parts if p is not None])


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
        "stats",
        "q0",
        "qd0",
        "drawn",
    ):
        out[k] = np.concatenate([p[k] for p in ps], axis=0)
    out["message"] = [m for p in ps for m in p["message"]]
    tr = [p["trajectory"] for p in ps]
    out["trajectory"] = None if any(t is None for t in tr) else np.concatenate(tr, axis=0)
    out["stat_names"] = ps[0]["stat_names"]
    out["trajectory_names"] = ps[0]["trajectory_names"]
    out["interrupted"] = any(p["interrupted"] for p in ps)
    return cast("_McResult", out)
