"""The three base (handle) modes of docs/MODEL.md: fixed, force-driven, prescribed 6-DOF motion."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import array, real, short
from .errors import InvalidParameterError
from .profiles import Profile, Spec, as_profile, constant

__all__ = ["Base", "FixedBase", "ForceDrivenBase", "PrescribedBase", "coordinate_names"]


class Base(abc.ABC):
    """Common interface of the base modes (abstract: use FixedBase, ForceDrivenBase or
    PrescribedBase)."""

    kind: str = ""
    #: Number of generalized coordinates in this mode: 3 (rho, phi, psi) or 4 (..., x).
    n_coords: int = 3

    @property
    def coordinates(self) -> tuple[str, ...]:
        return coordinate_names(self.n_coords)

    @abc.abstractmethod
    def spec(self) -> tuple[str, list[Spec]]:
        """(kind, profile specs) as the Rust core takes them."""

    @abc.abstractmethod
    def pose(
        self, t: ArrayLike, x: ArrayLike | None = None, h0: float = 0.0
    ) -> tuple[NDArray[np.float64], ...]:
        """Base position p_H (n, 3) and orientation R_H (n, 3, 3) at times ``t`` (numpy).

        ``h0`` is the parameter of the same name (the handle's height); in the force-driven mode
        pass the coordinate ``x`` (n,) of a result."""


def coordinate_names(n: int) -> tuple[str, ...]:
    return ("rho", "phi", "psi", "x")[:n]


def _rx(a: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)  # fmt: skip


def _ry(a: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)  # fmt: skip


def _rz(a: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)  # fmt: skip


def _times(t: ArrayLike) -> NDArray[np.float64]:
    """Times at which a pose is asked for, under the one rule for arrays (at least 1-D)."""
    return np.atleast_1d(array("t", t, expected="a time or an array of times (s)"))


def _continuous(name: str, p: Profile) -> Profile:
    if p.discontinuous:
        raise InvalidParameterError(
            f"{name}: a base-motion channel must be twice differentiable (its acceleration "
            "enters the equations); use smooth_step instead of step or pulse"
        )
    return p


@dataclass(frozen=True)
class FixedBase(Base):
    """The handle at rest at ``[0, 0, h0]``, tilted by the constant angle ``theta`` about j."""

    theta: float = 0.0
    kind = "fixed"
    n_coords = 3

    def __post_init__(self) -> None:
        if isinstance(self.theta, Profile):
            raise InvalidParameterError(
                f"FixedBase.theta = {short(self.theta)}: expected a constant angle in rad "
                "(for a tilt that changes in time use ForceDrivenBase or PrescribedBase)"
            )
        object.__setattr__(self, "theta", real("FixedBase.theta", self.theta))

    def spec(self) -> tuple[str, list[Spec]]:
        return ("fixed", [constant(self.theta).spec()])

    def pose(
        self, t: ArrayLike, x: ArrayLike | None = None, h0: float = 0.0
    ) -> tuple[NDArray[np.float64], ...]:
        tt = _times(t)
        p = np.zeros((tt.size, 3))
        p[:, 2] = h0
        return p, _ry(np.full(tt.size, self.theta))


@dataclass(frozen=True)
class ForceDrivenBase(Base):
    """The report's Lagrange case: the base (mass m1) slides along inertial i under ``force(t)``
    (N), and may be tilted at the same time by a prescribed ``theta(t)`` about j. Adds the
    coordinate x."""

    force: Profile | float = 0.0
    theta: Profile | float = 0.0
    kind = "force"
    n_coords = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", as_profile(self.force, "ForceDrivenBase.force"))
        th = _continuous("ForceDrivenBase.theta", as_profile(self.theta, "ForceDrivenBase.theta"))
        object.__setattr__(self, "theta", th)

    def spec(self) -> tuple[str, list[Spec]]:
        assert isinstance(self.force, Profile) and isinstance(self.theta, Profile)
        return ("force", [self.force.spec(), self.theta.spec()])

    def pose(
        self, t: ArrayLike, x: ArrayLike | None = None, h0: float = 0.0
    ) -> tuple[NDArray[np.float64], ...]:
        assert isinstance(self.theta, Profile)
        tt = _times(t)
        p = np.zeros((tt.size, 3))
        p[:, 2] = h0
        if x is not None:
            p[:, 0] = array("x", x, expected="the slide coordinate x at each time")
        return p, _ry(np.asarray(self.theta(tt), dtype=np.float64))


_CHANNELS = ("px", "py", "pz", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class PrescribedBase(Base):
    """The handle moved by a hand: ``p_H = [px, py, h0 + pz]`` (m) and
    ``R_H = R_z(yaw) R_y(pitch) R_x(roll)`` (rad), each channel a twice-differentiable profile
    or a constant. The report's base tilt theta is ``pitch``."""

    px: Profile | float = field(default=0.0)
    py: Profile | float = field(default=0.0)
    pz: Profile | float = field(default=0.0)
    roll: Profile | float = field(default=0.0)
    pitch: Profile | float = field(default=0.0)
    yaw: Profile | float = field(default=0.0)
    kind = "prescribed"
    n_coords = 3

    def __post_init__(self) -> None:
        for ch in _CHANNELS:
            name = f"PrescribedBase.{ch}"
            object.__setattr__(self, ch, _continuous(name, as_profile(getattr(self, ch), name)))

    @property
    def channels(self) -> dict[str, Profile]:
        return {ch: getattr(self, ch) for ch in _CHANNELS}

    def spec(self) -> tuple[str, list[Spec]]:
        return ("prescribed", [getattr(self, ch).spec() for ch in _CHANNELS])

    def pose(
        self, t: ArrayLike, x: ArrayLike | None = None, h0: float = 0.0
    ) -> tuple[NDArray[np.float64], ...]:
        tt = _times(t)
        v = {ch: np.asarray(getattr(self, ch)(tt), dtype=np.float64) for ch in _CHANNELS}
        p = np.stack([v["px"], v["py"], h0 + v["pz"]], -1)
        return p, _rz(v["yaw"]) @ _ry(v["pitch"]) @ _rx(v["roll"])
