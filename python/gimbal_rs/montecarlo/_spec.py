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
from ..simulate import _event_specs, _floats, _method, _stop_specs, solver_options

#: The base-motion channels, in the order the core takes them (docs/MODEL.md's 6-DOF convention).
CHANNELS: tuple[str, ...] = tuple(_core.BASE_CHANNELS)
#: Sample status codes.
STATUS: dict[str, int] = dict(_core.MC_STATUS)
_DEG = math.pi / 180.0
#: The columns a batch gains with events (when the first one fired, NaN where none did) and
#: with joint stops (the impacts per sample and the kinetic energy they took, J).
EVENT_COLUMNS: tuple[str, ...] = ("t_event",)
STOP_COLUMNS: tuple[str, ...] = ("n_impacts", "energy_lost")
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


def succeeded(status: ArrayLike) -> NDArray[np.bool_]:
    """Which samples succeeded: status 0, or 1 (a terminal event ended the run; scipy's
    ``success`` is true for both)."""
    return np.asarray(status) >= STATUS["success"]


def events_spec(events: object, joint_stops: object) -> dict[str, Any]:
    """A batch's built-in events and joint stops, as ``simulate`` takes them (the same
    objects, checked by the same rules); every sample runs with them."""
    ev = _event_specs(events) or []
    for i, e in enumerate(ev):
        if isinstance(e, tuple) and e[0] == "callable":
            raise InvalidParameterError(
                f"events[{i}] is a Python function: Monte Carlo runs its samples in Rust on all "
                "cores, without Python; use the built-in events of gimbal_rs.events "
                "(coordinate, rate, lock_index, camera_deviation, joint_stop), or simulate the "
                "runs one by one"
            )
    return {"events": ev, "joint_stops": _stop_specs(joint_stops) or []}
