"""Config sections that scenario files and Monte Carlo study files share: the gimbal's parameters
(a preset plus overrides), rigid-body inertias, and time profiles (including a spline through a
column of a CSV file).

Each function takes a :class:`~gimbal_rs.studies.schema.Validator` (which names the file in every
error) and the dotted key of the value it checks, and returns the object together with its
resolved, TOML-ready form (SI units, radians).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import profiles as _profiles
from .._files import csv_table
from ..errors import InvalidParameterError
from .schema import Validator, is_number

if TYPE_CHECKING:
    from ..params import GimbalParams

__all__ = [
    "SCALAR_PARAMS",
    "PARAM_KEYS",
    "PRESETS",
    "PROFILE_KINDS",
    "params",
    "inertia",
    "profile",
    "csv_columns",
]

SCALAR_PARAMS = ("m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "Lcam", "Hcam", "g", "h0")
PARAM_KEYS = ("preset", *SCALAR_PARAMS, "camera_offset", "I2", "I3", "Ic", "damping")
PRESETS = ("default", "balanced")
_MASSES = {"m1", "m2", "m3", "mc"}
_INERTIA_BODY = {"I2": "m2", "I3": "m3", "Ic": "mc"}

#: kind: (required keys, optional keys with defaults); every kind also takes ``scale``. A
#: spline takes either ``t`` and ``values`` or ``file`` and ``column`` (``time_column``).
PROFILE_KINDS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "constant": (("value",), {}),
    "sine": (("amplitude", "frequency"), {"phase": 0.0, "offset": 0.0}),
    "sum_of_sines": (("amplitudes", "frequencies"), {"phases": None, "offset": 0.0}),
    "smooth_step": (("t0", "t1"), {"v0": 0.0, "v1": 1.0}),
    "step": (("t0",), {"v1": 1.0, "v0": 0.0}),
    "pulse": (("t0", "width"), {"amplitude": 1.0}),
    "polynomial": (("coefficients",), {}),
    "spline": ((), {"t": None, "values": None, "file": None, "column": None, "time_column": "t"}),
    "sum": (("terms",), {}),
}
_ARRAYS = ("amplitudes", "frequencies", "phases", "t", "values", "coefficients")
#: Profile arguments that are angles (in the file's angle unit, like every angle it gives).
_PHASES = ("phase", "phases")
_STRINGS = ("file", "column", "time_column")
_NO_FUNCTIONS = (
    "a config file cannot hold Python code: sample the function into a CSV file and use "
    "{kind = 'spline', file = '...', column = '...'}, or build the profile in Python with "
    "gimbal_rs.profiles.from_function(fn, t)"
)


def params(v: Validator, key: str, t: dict[str, Any]) -> tuple[GimbalParams, dict[str, Any]]:
    """A :class:`~gimbal_rs.GimbalParams` from ``{preset = 'default'|'balanced', <overrides>}``
    and its resolved form (every parameter spelled out)."""
    from ..params import GimbalParams, box_inertia, cylinder_inertia

    v.check_keys(key, t, PARAM_KEYS)
    preset = v.string(f"{key}.preset", t.get("preset", "default"), PRESETS)
    kw: dict[str, Any] = {}
    for k in SCALAR_PARAMS:
        if k in t:
            if k in _MASSES:
                kw[k] = v.number(f"{key}.{k}", t[k], lo=0.0, lo_open=k == "mc")
            elif k == "h0":
                kw[k] = v.number(f"{key}.{k}", t[k])
            else:
                kw[k] = v.number(f"{key}.{k}", t[k], lo=0.0)
    if "camera_offset" in t:
        kw["camera_offset"] = v.vector(f"{key}.camera_offset", t["camera_offset"], 3)
    if "damping" in t:
        d = t["damping"]
        if is_number(d):
            d = [d, d, d]
        vals = v.vector(f"{key}.damping", d, 3)
        for i, x in enumerate(vals):
            if x < 0:
                raise v.fail(f"{key}.damping[{i}]", "a damping coefficient >= 0 (N m s/rad)", x)
        kw["damping"] = vals
    masses = {"m2": kw.get("m2", 0.25), "m3": kw.get("m3", 0.25), "mc": kw.get("mc", 0.80)}
    for k, body in _INERTIA_BODY.items():
        if k in t:
            kw[k] = inertia(v, f"{key}.{k}", t[k], masses[body], box_inertia, cylinder_inertia)
    try:
        p = GimbalParams.balanced(**kw) if preset == "balanced" else GimbalParams(**kw)
    except (InvalidParameterError, ValueError, TypeError) as e:
        raise v.error(key, f"impossible parameters: {e}") from None
    return p, p.to_dict()


def inertia(v: Validator, key: str, x: object, mass: float, box: Any, cyl: Any) -> Any:
    """A 3x3 inertia tensor from a 3x3 array, three principal moments, ``{box = [...]}`` or
    ``{cylinder = [r, h], axis = ...}`` (the body's own ``mass`` unless given)."""
    exp = (
        "a 3x3 array, 3 principal moments [Ixx, Iyy, Izz] (kg m^2), {box = [lx, ly, lz]} "
        "or {cylinder = [radius, height], axis = 'x'|'y'|'z'} (m; the body's own mass)"
    )
    if isinstance(x, dict):
        if "box" in x:
            v.check_keys(key, x, ("box", "mass"))
            m = v.number(f"{key}.mass", x.get("mass", mass), lo=0.0)
            lx, ly, lz = v.vector(f"{key}.box", x["box"], 3)
            for i, e in enumerate((lx, ly, lz)):
                if e < 0:
                    raise v.fail(f"{key}.box[{i}]", "an edge length >= 0 (m)", e)
            return box(m, lx, ly, lz)
        if "cylinder" in x:
            v.check_keys(key, x, ("cylinder", "axis", "mass"))
            m = v.number(f"{key}.mass", x.get("mass", mass), lo=0.0)
            r, h = v.vector(f"{key}.cylinder", x["cylinder"], 2)
            if r < 0 or h < 0:
                raise v.fail(f"{key}.cylinder", "[radius, height] >= 0 (m)", x["cylinder"])
            axis = v.string(f"{key}.axis", x.get("axis", "z"), ("x", "y", "z"))
            return cyl(m, r, h, axis=axis)
        raise v.fail(key, exp, x)
    if isinstance(x, list) and len(x) == 3 and all(isinstance(r, list) for r in x):
        a = np.array([v.vector(f"{key}[{i}]", r, 3) for i, r in enumerate(x)])
        if not np.allclose(a, a.T, rtol=0.0, atol=1e-15 + 1e-9 * np.abs(a).max()):
            raise v.fail(key, "a symmetric inertia tensor", x)
        if np.linalg.eigvalsh(a).min() < -1e-12 * max(1.0, float(np.abs(a).max())):
            raise v.fail(key, "a positive semi-definite inertia tensor", x)
        return a
    if isinstance(x, list) and len(x) == 3:
        d = v.vector(key, x, 3)
        for i, e in enumerate(d):
            if e < 0:
                raise v.fail(f"{key}[{i}]", "a principal moment >= 0 (kg m^2)", e)
        ixx, iyy, izz = d
        tol = 1e-15
        if ixx + iyy < izz - tol or ixx + izz < iyy - tol or iyy + izz < ixx - tol:
            raise v.fail(
                key, "principal moments obeying the triangle inequality (Ixx + Iyy >= Izz, ...)", x
            )
        return np.diag(d)
    raise v.fail(key, exp, x)


def profile(
    v: Validator, key: str, x: object, *, unit: float = 1.0, base_dir: Path | None = None
) -> tuple[_profiles.Profile, Any]:
    """A profile from a number (a constant) or a table ``{kind = ..., ...}``, with values in the
    file's unit (times ``unit`` gives SI) and phases in the file's angle unit (``v.unit``);
    ``base_dir`` is where a spline's CSV ``file`` is looked for when relative. Returns the
    profile and its resolved TOML form (SI units, radians)."""
    if is_number(x):
        c = v.number(key, x) * unit
        return _profiles.constant(c), c
    if not isinstance(x, dict):
        raise v.fail(key, "a number or a profile table {kind = '...', ...}", x)
    if "kind" not in x:
        raise v.missing(f"{key}.kind", f"one of {', '.join(PROFILE_KINDS)}")
    kind = x["kind"]
    if kind in ("function", "python", "callable", "from_function"):
        raise v.error(f"{key}.kind", f"{kind!r} is not a profile kind: {_NO_FUNCTIONS}")
    kind = v.string(f"{key}.kind", kind, tuple(PROFILE_KINDS))
    required, optional = PROFILE_KINDS[kind]
    v.check_keys(key, x, ("kind", *required, *optional, "scale"))
    for r in required:
        if r not in x:
            raise v.missing(f"{key}.{r}", f"a {kind!r} profile needs {', '.join(required)}")
    scale = v.number(f"{key}.scale", x.get("scale", 1.0)) * unit
    args: dict[str, Any] = {}
    for name in (*required, *optional):
        val = x.get(name, optional.get(name))
        if val is None:
            args[name] = None
        elif name == "terms":
            if not isinstance(val, list) or not val:
                raise v.fail(f"{key}.terms", "a non-empty array of profiles", val)
            args[name] = [
                profile(v, f"{key}.terms[{i}]", t, base_dir=base_dir) for i, t in enumerate(val)
            ]
        elif name in _ARRAYS:
            args[name] = v.vector(f"{key}.{name}", val)
        elif name in _STRINGS:
            args[name] = v.string(f"{key}.{name}", val)
        else:
            args[name] = v.number(f"{key}.{name}", val)
        if name in _PHASES and args[name] is not None:  # an angle: in rad from here on
            a = args[name]
            args[name] = [p * v.unit for p in a] if isinstance(a, list) else a * v.unit
    if kind == "spline":
        _spline_table(v, key, args, base_dir)
    try:
        if kind == "sum":
            prof: _profiles.Profile = _profiles.Sum(tuple(p for p, _ in args["terms"]))
        elif kind == "constant":
            prof = _profiles.constant(args["value"])
        elif kind == "polynomial":
            prof = _profiles.polynomial(*args["coefficients"])
        elif kind == "spline":
            prof = _profiles.spline(args["t"], args["values"])
        else:
            prof = getattr(_profiles, kind)(**args)
    except InvalidParameterError as e:
        raise v.error(key, str(e)) from None
    cfg: dict[str, Any] = {"kind": kind}
    for name, val in args.items():
        if name in _STRINGS:  # a CSV spline resolves to its table
            continue
        cfg[name] = [c for _, c in val] if name == "terms" else val
    cfg = {n: c for n, c in cfg.items() if c is not None}
    if scale != 1.0:
        prof = prof * scale
        cfg["scale"] = scale
    return prof, cfg


def _spline_table(v: Validator, key: str, args: dict[str, Any], base_dir: Path | None) -> None:
    """Fill a spline's ``t`` and ``values`` (inline, or from ``file``'s columns)."""
    inline = args["t"] is not None or args["values"] is not None
    if args["file"] is not None:
        if inline:
            raise v.error(key, "give the table inline (t, values) or from a file, not both")
        if args["column"] is None:
            raise v.missing(f"{key}.column", f"the name of the column of {args['file']!r} to play")
        path = Path(args["file"])
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
        cols = csv_columns(v, f"{key}.file", path, (args["time_column"], args["column"]))
        args["t"], args["values"] = cols[0].tolist(), cols[1].tolist()
    elif not inline:
        raise v.missing(
            key + ".t", "a 'spline' profile needs t and values, or file and column (a CSV file)"
        )
    else:
        for name in ("t", "values"):
            if args[name] is None:
                raise v.missing(f"{key}.{name}", "a 'spline' profile needs both t and values")
        if args["column"] is not None:
            raise v.error(f"{key}.column", "only a spline read from a file takes a column")


def csv_columns(
    v: Validator, key: str, path: Path, columns: tuple[str, ...]
) -> list[np.ndarray[Any, np.dtype[np.float64]]]:
    """The named columns of a CSV file with a header row, as float arrays (a regular file of at
    most :data:`~gimbal_rs._files.MAX_DATA_BYTES`; see :func:`gimbal_rs._files.csv_table`)."""
    try:
        return csv_table(path, columns)
    except InvalidParameterError as e:
        raise v.error(key, str(e)) from None
