"""Events and joint stops for ``simulate`` (scipy's ``solve_ivp(events=...)`` semantics).

An event is a function ``g(t, y)`` of the state ``y = [q, qd]`` whose zeros are located during
the run; like scipy's, it may carry ``terminal`` (bool, or a count of occurrences after which the
run stops) and ``direction`` (> 0: only rising zeros, < 0: only falling, 0: both). Any Python
callable works (it is called once per accepted step and a few times more per zero it brackets,
with the GIL: about 1 us per call); the built-in events below are evaluated in Rust and cost
nothing noticeable.

>>> import gimbal_rs as g
>>> from gimbal_rs import events
>>> r = g.simulate(g.GimbalParams(), [0, 0.5, 0], [0, 0, 0], (0.0, 2.0),
...                events=[events.coordinate("phi", 0.0, terminal=True)])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import count, real, short
from .errors import InvalidParameterError

__all__ = [
    "Event",
    "JointStop",
    "coordinate",
    "rate",
    "lock_index",
    "camera_deviation",
    "joint_stop",
]

_NAMES = ("rho", "phi", "psi", "x")


def _index(name: str | int, what: str, n: int = 4) -> int:
    if isinstance(name, str):
        if name not in _NAMES[:n]:
            raise InvalidParameterError(f"{what} = {name!r}: expected one of {_NAMES[:n]}")
        return _NAMES.index(name)
    try:
        return count(what, name, hi=n - 1)
    except InvalidParameterError:
        raise InvalidParameterError(
            f"{what} = {short(name)}: give a name {_NAMES[:n]} or an index 0 .. {n - 1}"
        ) from None




def terminal_count(terminal: object, what: str = "terminal") -> int:
    """scipy's ``terminal`` as a count: 0 (never stop), or the occurrence to stop at."""
    if terminal is None:
        return 0
    if isinstance(terminal, (bool, np.bool_)):
        return int(terminal)
    try:
        return count(what, terminal)
    except InvalidParameterError:
        raise InvalidParameterError(
            f"{what} = {short(terminal)}: the terminal attribute of an event must be a boolean "
            "or a positive integer (the occurrence to stop at)"
        ) from None


@dataclass(frozen=True)
class Event:
    """A built-in event, evaluated in Rust. Build it with the functions of this module.

    Attributes
    ----------
    kind : one of "coordinate", "rate", "lock_index", "camera_deviation", "joint_stop".
    index : the coordinate (0 rho, 1 phi, 2 psi, 3 x) or the joint stop it refers to.
    value : the level crossed (rad, rad/s, the lock index, or the deviation angle in rad).
    terminal : bool or the occurrence count at which the run stops (scipy's semantics).
    direction : > 0 rising zeros only, < 0 falling only, 0 both.
    """

    kind: str
    index: int = 0
    value: float = 0.0
    terminal: bool | int = False
    direction: float = 0.0

    def __post_init__(self) -> None:
        # The numbers under the one rule, kept as checked (terminal: a bool, or its count).
        t = self.terminal
        terminal_count(t, "Event.terminal")
        object.__setattr__(self, "index", count("Event.index", self.index))
        object.__setattr__(self, "value", real("Event.value", self.value))
        object.__setattr__(self, "terminal", bool(t) if t is None or isinstance(t, (bool, np.bool_))
                           else terminal_count(t, "Event.terminal"))  # fmt: skip
        object.__setattr__(self, "direction", real("Event.direction", self.direction))

    def spec(self) -> tuple[str, None, int, float, int, float]:
        return (self.kind, None, self.index, self.value, terminal_count(self.terminal),
                self.direction)  # fmt: skip


def coordinate(
    name: str | int, value: float, *, terminal: bool | int = False, direction: float = 0.0
) -> Event:
    """``q[name] - value``: a coordinate ('rho', 'phi', 'psi' or 'x') crossing ``value``."""
    return Event("coordinate", _index(name, "coordinate"), real("value", value),
                 terminal, real("direction", direction))  # fmt: skip


def rate(
    name: str | int, value: float, *, terminal: bool | int = False, direction: float = 0.0
) -> Event:
    """``qd[name] - value``: a rate crossing ``value`` (rad/s; m/s for x)."""
    return Event("rate", _index(name, "coordinate"), real("value", value),
                 terminal, real("direction", direction))  # fmt: skip


def lock_index(
    value: float, *, terminal: bool | int = False, direction: float = -1.0
) -> Event:
    """``|sin phi| - value``; by default it fires when the lock index falls below ``value``
    (the gimbal approaching lock)."""
    return Event("lock_index", 0, real("value", value), terminal,
                 real("direction", direction))  # fmt: skip


def camera_deviation(
    angle: float, *, terminal: bool | int = False, direction: float = 1.0
) -> Event:
    """The angle between the camera's pointing direction and its direction at the start, minus
    ``angle`` (rad, in (0, pi]); by default it fires when the camera deviates more than
    ``angle``."""
    return Event("camera_deviation", 0, real("angle", angle), terminal,
                 real("direction", direction))  # fmt: skip


def joint_stop(
    stop: int = 0, *, terminal: bool | int = False, direction: float = -1.0
) -> Event:
    """``(q - lower) (upper - q)`` of joint stop number ``stop`` (its index in ``joint_stops``):
    fires when the joint reaches either limit (at each impact)."""
    try:
        i = count("stop", stop)
    except InvalidParameterError:
        raise InvalidParameterError(
            f"stop = {short(stop)}: expected the index of a joint stop"
        ) from None
    return Event("joint_stop", i, 0.0, terminal, real("direction", direction))


@dataclass(frozen=True)
class JointStop:
    """Angle limits of one joint, as an event with restitution: when the joint reaches a limit
    (located on the dense output to near machine precision), an impulse along the joint's
    coordinate reverses its rate relative to the parent body, scaled by ``restitution`` in
    (0, 1] (Newton's impact law: the rates coupled to it through the mass matrix change too),
    and the run restarts there; ``restitution = 1`` conserves energy. Each impact is reported
    in ``SimulationResult.impacts`` with the kinetic energy it removed (docs/MODEL.md, "Joint
    stops").

    Attributes
    ----------
    joint : 'rho', 'phi' or 'psi' (or 0, 1, 2).
    lower, upper : the limits (rad), lower < upper; the run must start within them.
    restitution : coefficient of restitution e in (0, 1].
    """

    joint: str | int
    lower: float
    upper: float
    restitution: float = 1.0

    def __post_init__(self) -> None:
        # Checked here, under the one rule of numbers, so that a bad stop is refused where it
        # is made (the core checks the same ranges again on every run).
        _index(self.joint, "JointStop.joint", 3)
        lo, hi = real("JointStop.lower", self.lower), real("JointStop.upper", self.upper)
        if not lo < hi:
            raise InvalidParameterError(
                f"JointStop.lower = {lo}, JointStop.upper = {hi}: give finite limits "
                "lower < upper (rad)"
            )
        e = real("JointStop.restitution", self.restitution, lo=0.0, strict=True)
        if e > 1.0:
            raise InvalidParameterError(
                f"JointStop.restitution = {short(self.restitution)} must be in (0, 1] "
                "(1: elastic, energy conserved; smaller: energy lost at impact)"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "restitution", e)

    def spec(self) -> tuple[int, float, float, float]:
        return (_index(self.joint, "JointStop.joint", 3), self.lower, self.upper,
                self.restitution)  # fmt: skip
