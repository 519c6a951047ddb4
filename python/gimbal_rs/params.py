"""Gimbal parameters (docs/MODEL.md, 'Bodies and parameters') and rigid-body inertia helpers."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._validate import array, real
from .errors import InvalidParameterError

__all__ = ["GimbalParams", "box_inertia", "cylinder_inertia", "PARAM_LAYOUT"]

# The order in which parameters cross into Rust: the core's layout (src/model/params.rs), with each
# array's float count, e.g. "camera_offset[3]".
PARAM_LAYOUT = tuple(
    name + (f"[{math.prod(shape)}]" if shape else "") for name, _, shape in _core.PARAM_LAYOUT
)

_AXES = {"x": 0, "y": 1, "z": 2}


def _nonneg(owner: str, name: str, v: object) -> float:
    """``v`` as a finite float >= 0, or an InvalidParameterError naming it."""
    return real(f"{owner}: {name}", v, lo=0.0)


def _finite_tensor(owner: str, t: NDArray[np.float64]) -> NDArray[np.float64]:
    if not np.all(np.isfinite(t)):
        raise InvalidParameterError(
            f"{owner}: the inertia overflows double precision; give the mass in kg and the "
            "sizes in m (GimbalParams accepts inertia entries up to 1e12 kg m^2)"
        )
    return t


def box_inertia(m: float, lx: float, ly: float, lz: float) -> NDArray[np.float64]:
    """Inertia tensor (3, 3) of a solid box of mass ``m`` and edges ``lx, ly, lz`` about its centre.

    The box's edges lie along the body frame's x, y and z axes.
    """
    m, lx, ly, lz = (np.float64(_nonneg("box_inertia", n, v))
                     for n, v in (("m", m), ("lx", lx), ("ly", ly), ("lz", lz)))  # fmt: skip
    with np.errstate(over="ignore", invalid="ignore"):
        t = (m / 12.0) * np.diag([ly**2 + lz**2, lx**2 + lz**2, lx**2 + ly**2])
    return _finite_tensor("box_inertia", t)


def cylinder_inertia(m: float, r: float, h: float, axis: str = "z") -> NDArray[np.float64]:
    """Inertia tensor (3, 3) of a solid cylinder (mass ``m``, radius ``r``, height ``h``).

    ``axis`` ('x', 'y' or 'z') is the body-frame axis the cylinder's symmetry axis lies along.
    """
    if not isinstance(axis, str) or axis not in _AXES:
        raise InvalidParameterError(f"cylinder_inertia: axis = {axis!r}; expected 'x', 'y' or 'z'")
    m, r, h = (np.float64(_nonneg("cylinder_inertia", n, v))
               for n, v in (("m", m), ("r", r), ("h", h)))  # fmt: skip
    with np.errstate(over="ignore", invalid="ignore"):
        axial = 0.5 * m * r**2
        transverse = m * (3.0 * r**2 + h**2) / 12.0
    d = [transverse] * 3
    d[_AXES[axis]] = axial
    return _finite_tensor("cylinder_inertia", np.diag(d))


def _zeros33() -> NDArray[np.float64]:
    return np.zeros((3, 3))


@dataclass(frozen=True, eq=False)
class GimbalParams:
    """Physical parameters of the 2.5-axis gimbal; defaults are docs/MODEL.md's.

    Masses in kg, lengths in m. ``camera_offset`` is the camera's centre of mass in frame C
    relative to motor 3 (default ``[Lcam/3, 0, Hcam/2]``). ``I2``, ``I3``, ``Ic`` are the
    rotational inertia tensors (3, 3) of motor 2 (in frame A), motor 3 (in B) and the camera
    (in C) about their own centres of mass; zero tensors give the report's point-mass model.
    ``damping`` holds the viscous joint damping (N m s/rad) of the rho, phi and psi joints.

    Accepted ranges (checked by the core; beyond them the model would overflow double
    precision): masses 0..1e6 kg (m2, m3, mc > 0), lengths 0..1e3 m, each camera_offset
    component within +-1e3 m, g 0..1e4 m/s^2, |h0| <= 1e6 m, inertia entries within
    +-1e12 kg m^2 (symmetric, positive semi-definite, obeying the triangle inequality),
    damping 0..1e12 N m s/rad. Anything else raises InvalidParameterError naming the field.
    """

    m1: float = 0.35
    m2: float = 0.25
    m3: float = 0.25
    mc: float = 0.80
    L1a: float = 0.12
    L1b: float = 0.15
    L2a: float = 0.12
    L2b: float = 0.10
    Lcam: float = 0.12
    Hcam: float = 0.08
    g: float = 9.81
    h0: float = 0.0
    camera_offset: ArrayLike | None = None
    I2: ArrayLike = field(default_factory=_zeros33)
    I3: ArrayLike = field(default_factory=_zeros33)
    Ic: ArrayLike = field(default_factory=_zeros33)
    damping: ArrayLike = (0.0, 0.0, 0.0)
    if TYPE_CHECKING:  # an attribute __post_init__ sets (not a field at run time)
        _flat: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        for f in ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0"):
            # The number's type here; its range (and finiteness) in the core's validation.
            object.__setattr__(self, f, real(f"GimbalParams.{f}", getattr(self, f), finite=False))
        if self.camera_offset is None:
            c = np.array([self.Lcam / 3.0, 0.0, self.Hcam / 2.0])
        else:
            c = _as_array("camera_offset", self.camera_offset, (3,))
        object.__setattr__(self, "camera_offset", c)
        for f in ("I2", "I3", "Ic"):
            object.__setattr__(self, f, _as_array(f, getattr(self, f), (3, 3)))
        object.__setattr__(self, "damping", _as_array("damping", self.damping, (3,)))
        # Full physical validation (signs, positive semi-definiteness, triangle inequality)
        # lives in the Rust core so that every entry point shares it.
        flat = self._flatten()
        flat.setflags(write=False)
        _core.validate_params(flat)
        object.__setattr__(self, "_flat", flat)

    # -- presets -------------------------------------------------------------------------------
    @classmethod
    def balanced(cls, **overrides: object) -> GimbalParams:
        """The balanced preset of docs/MODEL.md: ``L2a = L1a``, ``camera_offset = [0, 0, L2b]``,
        the camera a solid box Lcam x 0.07 x Hcam, motors 2 and 3 solid cylinders (r 0.025 m,
        h 0.03 m) along their own motor axes (x_A and z_B). Keyword overrides are applied on top
        (masses and lengths given here also resize the inertias).

        The balance conditions are kept: ``L2a`` given alone moves ``L1a`` with it (and ``L1a``
        alone moves ``L2a``), so the motor axes still meet at the camera's centre of mass;
        ``L1a`` and ``L2a`` given with different values raise InvalidParameterError. To
        unbalance the preset on purpose, move the camera: ``balanced(camera_offset=[0.015, 0,
        L2b])`` (nose-heavy by 15 mm; ``is_balanced`` is then False), or use
        ``balanced().replace(L2a=...)`` for motor axes that do not meet."""
        for k in overrides:
            if k not in _FIELDS:
                raise InvalidParameterError(
                    f"GimbalParams.balanced: unknown parameter {k!r}; expected one of "
                    f"{', '.join(_FIELDS)}"
                )
        if "L2a" in overrides and "L1a" in overrides:
            l1a, l2a = cls(L1a=overrides["L1a"]).L1a, cls(L2a=overrides["L2a"]).L2a  # type: ignore[arg-type]
            if l1a != l2a:
                raise InvalidParameterError(
                    f"GimbalParams.balanced: L1a = {l1a!r} and L2a = {l2a!r} differ, so the motor "
                    "axes would not meet and the preset would not be balanced; give one of them "
                    "(the other follows), or use GimbalParams.balanced().replace(L2a=...) for "
                    "an unbalanced design on purpose"
                )
        elif "L2a" in overrides:
            overrides = {**overrides, "L1a": overrides["L2a"]}
        base = cls(**{k: v for k, v in overrides.items() if k in _SCALARS})  # type: ignore[arg-type]
        kw: dict[str, object] = {
            "L2a": base.L1a,
            "camera_offset": np.array([0.0, 0.0, base.L2b]),
            "Ic": box_inertia(base.mc, base.Lcam, 0.07, base.Hcam),
            "I2": cylinder_inertia(base.m2, 0.025, 0.03, axis="x"),
            "I3": cylinder_inertia(base.m3, 0.025, 0.03, axis="z"),
        }
        kw.update(overrides)
        return dataclasses.replace(base, **kw)  # type: ignore[arg-type]

    def replace(self, **changes: object) -> GimbalParams:
        """A copy with some fields changed (``dataclasses.replace``)."""
        unknown = [k for k in changes if k not in _FIELDS]
        if unknown:
            raise InvalidParameterError(
                f"GimbalParams.replace: unknown parameter(s) {unknown}; expected one of "
                f"{', '.join(_FIELDS)}"
            )
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    # -- geometry ------------------------------------------------------------------------------
    @property
    def axes_intersect(self) -> bool:
        """True when the three motor axes meet in one point (``L2a == L1a``)."""
        return bool(abs(self.L2a - self.L1a) <= 1e-12 * max(1.0, abs(self.L1a)))

    @property
    def is_balanced(self) -> bool:
        """True when the axes meet and the camera's centre of mass is at their common point."""
        c = np.asarray(self.camera_offset)
        return self.axes_intersect and bool(np.allclose(c, [0.0, 0.0, self.L2b], atol=1e-12))

    @property
    def total_mass(self) -> float:
        return self.m1 + self.m2 + self.m3 + self.mc

    def to_array(self) -> NDArray[np.float64]:
        """The flat float64 layout (``PARAM_LAYOUT``) the Rust core takes (read-only)."""
        return self._flat

    def _flatten(self) -> NDArray[np.float64]:
        return np.concatenate(
            [np.ravel(getattr(self, name)) for name, _, _ in _core.PARAM_LAYOUT]
        ).astype(np.float64)

    def to_dict(self) -> dict[str, object]:
        """Plain-Python fields (lists for arrays), e.g. for TOML/JSON output."""
        out: dict[str, object] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GimbalParams):
            return NotImplemented
        return bool(np.array_equal(self.to_array(), other.to_array()))

    def __repr__(self) -> str:
        parts = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                if not v.any():
                    continue
                v = np.round(v, 12).tolist()
            parts.append(f"{f.name}={v!r}")
        return f"GimbalParams({', '.join(parts)})"


_SCALARS = ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0")
_FIELDS = (*_SCALARS, "camera_offset", "I2", "I3", "Ic", "damping")


def _as_array(name: str, value: object, shape: Sequence[int]) -> NDArray[np.float64]:
    """A field's own read-only copy, under the one rule for arrays."""
    a = array(f"GimbalParams.{name}", value, shape=tuple(shape), copy=True,
              expected=f"an array of shape {tuple(shape)} of real numbers")  # fmt: skip
    a.setflags(write=False)
    return a
