"""How each sample starts: its equilibrium or given angles, offsets and rates."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import array, short
from ..errors import InvalidParameterError
from .distributions import _args, as_distribution


@dataclass(frozen=True)
class Initial:
    """How each sample starts.

    ``mode="equilibrium"`` (default): at the static equilibrium for the handle's pose at t = 0,
    found from ``guess`` (see :func:`gimbal_rs.equilibrium`), plus ``q`` as offsets (numbers or
    distributions, rad). ``mode="given"``: ``q`` are the angles themselves. ``qd`` are the
    initial joint rates (rad/s, relative to the handle) in both modes.
    """

    mode: str = "equilibrium"
    guess: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q: tuple[Any, Any, Any] = (0.0, 0.0, 0.0)
    qd: tuple[Any, Any, Any] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.mode, str) or self.mode not in ("equilibrium", "given"):
            raise InvalidParameterError(
                f"initial.mode = {self.mode!r}: expected 'equilibrium' or 'given'"
            )
        for f in ("guess", "q", "qd"):
            v = getattr(self, f)
            if isinstance(v, Mapping):
                unknown = set(v) - {"rho", "phi", "psi"}
                if unknown:
                    raise InvalidParameterError(f"initial.{f}: unknown angle(s) {sorted(unknown)}")
                v = [v.get(a, 0.0) for a in ("rho", "phi", "psi")]
            elif hasattr(v, "__array__") and not isinstance(v, np.generic):
                # An array or a pandas Series: three numbers under the one rule for arrays.
                a = array(f"initial.{f}", v, expected="3 values (rho, phi, psi)")
                v = a.tolist() if a.ndim == 1 else a
            if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != 3:
                raise InvalidParameterError(
                    f"initial.{f} = {short(v)}: expected 3 values (rho, phi, psi)"
                )
            object.__setattr__(self, f, tuple(v))
        guess = _args("initial.guess", **dict(zip(("rho", "phi", "psi"), self.guess, strict=True)))
        if not all(map(math.isfinite, guess)):
            raise InvalidParameterError(f"initial.guess = {guess}: expected 3 finite angles (rad)")
        object.__setattr__(self, "guess", guess)
        for f in ("q", "qd"):
            ds = tuple(
                as_distribution(x, f"initial.{f}[{a}]")
                for x, a in zip(getattr(self, f), ("rho", "phi", "psi"), strict=True)
            )
            object.__setattr__(self, f, ds)

    def spec(self) -> dict[str, Any]:
        return {
            "equilibrium": self.mode == "equilibrium",
            "guess": list(self.guess),
            "q": [d.spec() for d in self.q],
            "qd": [d.spec() for d in self.qd],
        }
