"""The names of the parameters a study can vary and their index in the core's flat layout
(``_core.PARAM_LAYOUT``, defined once in src/model/params.rs)."""

from __future__ import annotations

from .. import _core
from ..errors import InvalidParameterError

_SCALARS = tuple(name for name, _, shape in _core.PARAM_LAYOUT if not shape)
_ARRAYS = {name: (off, tuple(shape)) for name, off, shape in _core.PARAM_LAYOUT if shape}
_AXES = {"x": 0, "y": 1, "z": 2, "rho": 0, "phi": 1, "psi": 2}


def param_index(name: str) -> int:
    """Index of a parameter in the flat layout: ``"mc"``, ``"camera_offset[0]"`` (or
    ``"camera_offset.x"``), ``"damping[1]"`` (or ``"damping.phi"``), ``"Ic[2,2]"``."""
    if not isinstance(name, str):
        raise InvalidParameterError(
            f"vary: parameter name = {name!r}: expected a string such as 'mc' or 'damping.phi'"
        )
    if name in _SCALARS:
        return _SCALARS.index(name)
    base, _, rest = name.replace("]", "").replace("[", ".").partition(".")
    if base in _ARRAYS and rest:
        off, shape = _ARRAYS[base]
        parts = [p.strip() for p in rest.replace(",", ".").split(".") if p.strip()]
        try:
            idx = [_AXES[p] if p in _AXES else int(p) for p in parts]
        except ValueError:
            idx = []
        if len(idx) == len(shape) and all(0 <= i < n for i, n in zip(idx, shape, strict=True)):
            return off + (idx[0] if len(idx) == 1 else idx[0] * 3 + idx[1])
    raise InvalidParameterError(
        f"vary: unknown parameter {name!r}; expected one of {', '.join(_SCALARS)}, "
        "camera_offset[i], damping[i] (or .x/.y/.z, .rho/.phi/.psi), I2[i,j], I3[i,j], Ic[i,j]"
    )
