"""What the core's Monte Carlo entry points take: the channel order, the status codes, the
random-stream keys and the integrator job."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidParameterError

#: The base-motion channels, in the order the core takes them (MODEL.md's 6-DOF convention).
CHANNELS = ("px", "py", "pz", "roll", "pitch", "yaw")
#: Sample status codes.
STATUS = {
    "success": 0,
    "integration_failed": -1,
    "model_error": -2,
    "not_run": -3,
    "internal_error": -4,
}
_G = 9.81
_DEG = math.pi / 180.0
FloatArray = NDArray[np.float64]


def _key(name: str) -> int:
    """FNV-1a 64 of ``name``: the stream key (the same function as the core's ``key_of``)."""
    h = 0xCBF29CE484222325
    for b in name.encode():
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def _job(
    t_end: float,
    t_eval: FloatArray | None,
    stats_at: str,
    record: bool,
    rtol: float,
    atol: float | ArrayLike,
    first_step: float | None,
    max_step: float,
    max_steps: int,
    engine: str = "lanes",
) -> dict[str, Any]:
    if engine not in ("lanes", "scalar"):
        raise InvalidParameterError(f"engine = {engine!r}: expected 'lanes' or 'scalar'")
    return {
        "engine": engine,
        "t0": 0.0,
        "t1": float(t_end),
        "t_eval": None if t_eval is None else [float(x) for x in t_eval],
        "stats_at": stats_at,
        "record": bool(record),
        "rtol": float(rtol),
        "atol": [float(a) for a in np.atleast_1d(np.asarray(atol, dtype=np.float64))],
        "first_step": None if first_step is None else float(first_step),
        "max_step": float(max_step),
        "max_steps": int(max_steps),
    }
