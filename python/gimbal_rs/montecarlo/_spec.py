"""What the core's Monte Carlo entry points take: the channel order and the status codes (both
defined in the core and read from it) and the integrator job."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import real
from ..errors import InvalidParameterError
from ..simulate import _floats, _method, solver_options

#: The base-motion channels, in the order the core takes them (docs/MODEL.md's 6-DOF convention).
CHANNELS: tuple[str, ...] = tuple(_core.BASE_CHANNELS)
#: Sample status codes.
STATUS: dict[str, int] = dict(_core.MC_STATUS)
_DEG = math.pi / 180.0
FloatArray = NDArray[np.float64]


def _job(
    t_end: float,
    t_eval: ArrayLike | None,
    stats_at: str,
    record: bool,
    rtol: float,
    atol: float | ArrayLike,
    first_step: float | None,
    max_step: float,
    max_steps: int,
    engine: str,
    method: str,
) -> dict[str, Any]:
    """The integrator job of a batch, every option checked (as for ``simulate``)."""
    if not isinstance(engine, str) or engine not in ("lanes", "scalar"):
        raise InvalidParameterError(f"engine = {engine!r}: expected 'lanes' or 'scalar'")
    if not isinstance(stats_at, str) or stats_at not in ("steps", "t_eval"):
        raise InvalidParameterError(f"stats_at = {stats_at!r}: expected 'steps' or 't_eval'")
    t1 = real("t_end", t_end)
    if not t1 > 0:
        raise InvalidParameterError(f"t_end = {t_end!r}: expected a duration > 0 (s)")
    te = None if t_eval is None else _floats("t_eval", t_eval, "an array of output times")
    rtol_f, atol_a, fs, ms, steps = solver_options(rtol, atol, first_step, max_step, max_steps)
    return {
        "engine": engine,
        "t0": 0.0,
        "t1": t1,
        "t_eval": None if te is None else te.tolist(),
        "stats_at": stats_at,
        "record": bool(record),
        "rtol": rtol_f,
        "atol": atol_a.tolist(),
        "first_step": fs,
        "max_step": ms,
        "max_steps": steps,
        "method": _method(method),
    }
