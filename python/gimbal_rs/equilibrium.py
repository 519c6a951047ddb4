"""The static resting pose of the gimbal under gravity, for a handle held still in a given pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._validate import array, real, short
from .base import Base, FixedBase, ForceDrivenBase
from .errors import InvalidParameterError
from .params import GimbalParams

__all__ = ["equilibrium", "EquilibriumInfo"]


@dataclass(frozen=True)
class EquilibriumInfo:
    """How the search ended: the pose ``q`` (rho, phi, psi), the largest remaining |dV/dq|
    (N m), the Hessian of V's eigenvalues (ascending, N m/rad; a zero one is a neutral
    direction) and the Newton iterations."""

    q: NDArray[np.float64]
    gradient: float
    curvatures: NDArray[np.float64]
    iterations: int

    @property
    def neutral(self) -> bool:
        """True when some direction is neutral (e.g. rho on a level base)."""
        return bool(abs(self.curvatures[0]) <= 1e-6 * max(1.0, abs(self.curvatures[-1])))


def equilibrium(
    params: GimbalParams,
    base: Base | None = None,
    *,
    guess: ArrayLike = (0.0, 0.0, 0.0),
    t: float = 0.0,
    full_output: bool = False,
) -> NDArray[np.float64] | EquilibriumInfo:
    """The static equilibrium q = (rho, phi, psi): the gimbal at rest under gravity, with the
    handle held still in ``base``'s pose at time ``t`` (a FixedBase's tilt, or a
    PrescribedBase's position and orientation at ``t``; its motion is ignored).

    Which one, when several exist: the local minimum of the potential energy V(q) that descent
    from ``guess`` reaches (a modified Newton method on the generalized gravity force with a
    line search on V, in the Rust core). It is stable: the Hessian of V is positive
    semi-definite there. Directions gravity does not act on keep the guess's value: rho on a
    level base (motor 1's axis is vertical) and psi when the camera is balanced. From the
    default guess q = 0, which for the unbalanced default gimbal is a saddle (the camera's
    offset can swing down either way), the search leaves along the direction of most negative
    curvature, signed so that its largest component is positive: for docs/MODEL.md's defaults
    this is phi = -0.413 rad, psi = +pi/2 (the camera's centre of mass hangs below motor 3);
    ``guess=(0, 0.3, -1.5)`` gives the mirror image phi = +0.413, psi = -pi/2. The balanced
    preset rests at phi = 0, which in this z-x-z gimbal is also the gimbal lock.

    Returns the pose (3,) or, with ``full_output``, an :class:`EquilibriumInfo`.

    Raises
    ------
    InvalidParameterError
        A force-driven base (its slide has no rest position under gravity), bad inputs (``t``
        must be finite, ``guess`` three finite angles).
    IntegrationError
        The search did not converge (try another guess).
    """
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(f"params must be a GimbalParams, got {type(params).__name__}")
    base = FixedBase() if base is None else base
    if isinstance(base, ForceDrivenBase):
        raise InvalidParameterError(
            "equilibrium: a force-driven base slides freely, so it has no rest position; use a "
            "FixedBase (a tilt) or a PrescribedBase (a pose)"
        )
    if not isinstance(base, Base):
        raise InvalidParameterError(f"base must be a FixedBase or PrescribedBase, got {base!r}")
    g = array("guess", guess, expected="3 finite angles (rad)", finite=True).reshape(-1)
    if g.shape != (3,):
        raise InvalidParameterError(f"guess = {short(guess)}: expected 3 finite angles (rad)")
    tf = real("t", t)
    out = _core.equilibrium(params.to_array(), base.spec(), g.tolist(), tf)
    info = EquilibriumInfo(
        q=np.asarray(out["q"]),
        gradient=float(out["gradient"]),
        curvatures=np.asarray(out["curvatures"]),
        iterations=int(out["iterations"]),
    )
    return info if full_output else info.q
