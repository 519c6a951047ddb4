"""Independent sympy reference of the gimbal's equations of motion (Lagrange, docs/MODEL.md).

This module re-derives ``M(q, t) q'' = f(q, q', t)`` from nothing but docs/MODEL.md's positions and
orientations, so that the Rust core can be checked against it:

* positions ``p1 = p_H``, ``p2 = p1 + R_A [L1a, 0, L1b]``, ``p3 = p2 + R_B [-L2a, 0, -L2b]``,
  ``pc = p3 + R_C c`` with ``R_A = R_H Rz(rho)``, ``R_B = R_A Rx(phi)``, ``R_C = R_B Rz(psi)``,
  every coordinate and every base channel a sympy function of time;
* velocities are sympy's total time derivatives of those positions (not the report's
  hand-written velocities);
* angular velocities come from the rotation matrices themselves: the body-frame rate of
  ``R = R_1 ... R_n`` is read off ``skew(w) = R^T R'``, built factor by factor with the product
  rule ``(R S)^T (R S)' = S^T (R^T R') S + S^T S'`` and checked to be skew-symmetric;
* ``T = sum m_i |v_i|^2 / 2 + w_i . I_i w_i / 2`` (body-frame rates against body-frame tensors),
  ``V = g sum m_i z_i`` over all four masses, ``L = T - V``;
* ``M = d2L/dq'dq'`` and ``f = dL/dq - (d2L/dq'dq) q' - d2L/(dq' dt) + Q``, the last derivative
  being the explicit time partial carried by the base channels (value, rate and acceleration);
  ``Q`` holds the viscous damping and the joint torques on (rho, phi, psi) and ``F(t)`` on x.

Parameters (masses, lengths, g, h0, camera offset, the 27 inertia entries, damping) stay symbols,
so one derivation per base mode serves every parameter set. The expressions are turned into
plain-Python (``math``) functions with common-subexpression elimination and cached in-process
(``functools.lru_cache``) and on disk (the generated source, under ``$GIMBAL_RS_REFERENCE_CACHE``
or ``~/.cache/gimbal_rs/reference``; set the variable to ``0`` or ``off`` to disable), keyed by
this file's contents and the sympy version. It shares no code with the Rust core: the only common
code is ``gimbal_rs.profiles`` to evaluate base-motion and force profiles (evaluated by the core;
checked against their closed forms in ``tests/test_api.py``), and the parameter and base-mode
containers.

It is slow (a Python call per evaluation) and meant for tests and cross-checks, not for studies.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import array, real, short
from .base import Base, FixedBase
from .errors import InvalidParameterError
from .params import GimbalParams
from .profiles import Profile, as_profile

__all__ = [
    "mass_matrix",
    "forcing",
    "rhs",
    "energy",
    "momentum",
    "kinematics",
    "derivation_seconds",
]

_FIXED = FixedBase()
_QNAMES = ("rho", "phi", "psi", "x")
_CHANNELS = {
    "fixed": ("theta",),  # a constant: its rate and acceleration are zero
    "force": ("theta",),
    "prescribed": ("px", "py", "pz", "roll", "pitch", "yaw"),
}
_PARAM_NAMES = (
    "m1", "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "g", "h0", "c0", "c1", "c2",
    *(f"I2_{i}{j}" for i in range(3) for j in range(3)),
    *(f"I3_{i}{j}" for i in range(3) for j in range(3)),
    *(f"Ic_{i}{j}" for i in range(3) for j in range(3)),
    "d0", "d1", "d2",
)  # fmt: skip
# Groups of outputs, each lambdified into one function of the same argument list.
_GROUPS = ("dynamics", "energy", "momentum", "kinematics")

#: Wall time (s) each base mode's symbolic derivation took in this process (0 when it was read
#: from the disk cache), for reporting.
derivation_seconds: dict[str, float] = {}


# --------------------------------------------------------------------------------------------
# Symbolic derivation
# --------------------------------------------------------------------------------------------
def _elementary(axis: str, a: Any) -> Any:
    import sympy as sp

    c, s = sp.cos(a), sp.sin(a)
    if axis == "x":
        return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@functools.cache
def _rate_rule(axis: str) -> tuple[Any, Any, Any, Any]:
    """Body-frame rate after appending the elementary factor ``S = R_axis(alpha)`` to a chain
    whose body-frame rate is ``w``: from ``skew(w') = S^T skew(w) S + S^T S'``.

    Returns (w' components, placeholder w symbols, alpha, alpha') for substitution."""
    import sympy as sp

    w = sp.symbols("w_0 w_1 w_2", real=True)
    al, ald = sp.symbols("alpha alpha_d", real=True)
    s_mat = _elementary(axis, al)
    s_dot = s_mat.diff(al) * ald  # d/dt S(alpha(t)) with alpha' = ald
    wx = sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    big_w = (s_mat.T * wx * s_mat + s_mat.T * s_dot).applyfunc(sp.trigsimp)
    sym = (big_w + big_w.T).applyfunc(sp.trigsimp)
    if sym != sp.zeros(3, 3):  # pragma: no cover - a derivation self-check
        raise AssertionError(f"R^T R' is not skew-symmetric for axis {axis}: {sym}")
    return (big_w[2, 1], big_w[0, 2], big_w[1, 0]), w, al, ald


def _body_rate(factors: Sequence[tuple[str, Any]], t: Any) -> list[Any]:
    """Body-frame angular velocity of ``R = prod R_axis(angle(t))`` (``skew(w) = R^T R'``)."""
    import sympy as sp

    w: list[Any] = [sp.Integer(0)] * 3
    for axis, ang in factors:
        comps, wsym, al, ald = _rate_rule(axis)
        sub = {wsym[0]: w[0], wsym[1]: w[1], wsym[2]: w[2], al: ang, ald: sp.diff(ang, t)}
        w = [c.xreplace(sub) for c in comps]
    return w


def _chain(factors: Sequence[tuple[str, Any]]) -> Any:
    import sympy as sp

    r = sp.eye(3)
    for axis, ang in factors:
        r = r * _elementary(axis, ang)
    return r


def _derive(kind: str) -> tuple[list[Any], dict[str, list[Any]]]:
    """(argument symbols, {group: expressions}) of one base mode."""
    import sympy as sp

    t = sp.Symbol("t", real=True)
    n = 4 if kind == "force" else 3
    P = dict(zip(_PARAM_NAMES, sp.symbols(_PARAM_NAMES, real=True), strict=True))
    i2, i3, ic = (sp.Matrix(3, 3, [P[f"{b}_{i}{j}"] for i in range(3) for j in range(3)])
                  for b in ("I2", "I3", "Ic"))  # fmt: skip
    q_sym = sp.symbols(_QNAMES[:n], real=True)
    qd_sym = sp.symbols([f"{s}_d" for s in _QNAMES[:n]], real=True)
    q_fun = [sp.Function(s, real=True)(t) for s in _QNAMES[:n]]
    chans = _CHANNELS[kind]
    b_sym = {c: sp.symbols(f"{c}_0 {c}_1 {c}_2", real=True) for c in chans}
    tau = sp.symbols("tau_0 tau_1 tau_2", real=True)
    force = sp.Symbol("F", real=True)
    h0 = P["h0"]

    if kind == "fixed":
        theta = b_sym["theta"][0]  # a constant symbol: no time dependence at all
        p_h = sp.Matrix([0, 0, h0])
        base_factors: list[tuple[str, Any]] = [("y", theta)]
        b_fun: dict[str, Any] = {}
    else:
        b_fun = {c: sp.Function(c, real=True)(t) for c in chans}
        if kind == "force":
            p_h = sp.Matrix([q_fun[3], 0, h0])
            base_factors = [("y", b_fun["theta"])]
        else:
            p_h = sp.Matrix([b_fun["px"], b_fun["py"], h0 + b_fun["pz"]])
            base_factors = [("z", b_fun["yaw"]), ("y", b_fun["pitch"]), ("x", b_fun["roll"])]
    fa = [*base_factors, ("z", q_fun[0])]
    fb = [*fa, ("x", q_fun[1])]
    fc = [*fb, ("z", q_fun[2])]
    r_h, r_a, r_b, r_c = _chain(base_factors), _chain(fa), _chain(fb), _chain(fc)
    cvec = sp.Matrix([P["c0"], P["c1"], P["c2"]])
    p1 = p_h
    p2 = p1 + r_a * sp.Matrix([P["L1a"], 0, P["L1b"]])
    p3 = p2 + r_b * sp.Matrix([-P["L2a"], 0, -P["L2b"]])
    pc = p3 + r_c * cvec
    masses = (P["m1"], P["m2"], P["m3"], P["mc"])
    pos = (p1, p2, p3, pc)
    vel = [p.diff(t) for p in pos]  # total time derivatives
    w_a, w_b, w_c = (sp.Matrix(_body_rate(f, t)) for f in (fa, fb, fc))
    w_h = sp.Matrix(_body_rate(base_factors, t))

    kin_t = sum((m * v.dot(v) for m, v in zip(masses, vel, strict=True)), sp.Integer(0)) / 2
    rot_t = ((w_a.T * i2 * w_a)[0] + (w_b.T * i3 * w_b)[0] + (w_c.T * ic * w_c)[0]) / 2
    pot_v = P["g"] * sum((m * p[2] for m, p in zip(masses, pos, strict=True)), sp.Integer(0))

    # Functions of time -> plain symbols: q(t) -> q, q'(t) -> q_d, b(t), b', b'' -> b_0, b_1, b_2.
    sub: dict[Any, Any] = {}
    for qf, qs, qds in zip(q_fun, q_sym, qd_sym, strict=True):
        sub[sp.Derivative(qf, t)] = qds
        sub[qf] = qs
    for c, bf in b_fun.items():
        sub[sp.Derivative(bf, (t, 2))] = b_sym[c][2]
        sub[sp.Derivative(bf, t)] = b_sym[c][1]
        sub[bf] = b_sym[c][0]

    def plain(e: Any) -> Any:
        out = e.xreplace(sub)
        if out.has(t):  # pragma: no cover - a derivation self-check
            raise AssertionError(f"time left in an expression after substitution: {out}")
        return out

    big_t = plain(kin_t + rot_t)
    big_v = plain(pot_v)
    lag = big_t - big_v
    p_gen = [sp.diff(lag, qd) for qd in qd_sym]  # generalized momenta dL/dq'
    mass = [[sp.diff(p_gen[i], qd_sym[j]) for j in range(n)] for i in range(n)]
    dl_dq = [sp.diff(lag, qs) for qs in q_sym]
    f_exprs = []
    for i in range(n):
        fi = dl_dq[i] - sum((sp.diff(p_gen[i], q_sym[j]) * qd_sym[j] for j in range(n)),
                            sp.Integer(0))  # fmt: skip
        if kind != "fixed":  # explicit time partial of dL/dq' through the base channels
            for c in chans:
                b0, b1, b2 = b_sym[c]
                fi -= sp.diff(p_gen[i], b0) * b1 + sp.diff(p_gen[i], b1) * b2
        if i < 3:
            fi += -P[f"d{i}"] * qd_sym[i] + tau[i]
        else:
            fi += force
        f_exprs.append(fi)
    upper = [mass[i][j] for i in range(n) for j in range(i, n)]
    kin_out: list[Any] = []
    for p in pos:
        kin_out += list(plain(p))
    for v in vel:
        kin_out += list(plain(v))
    for r in (r_h, r_a, r_b, r_c):
        kin_out += list(plain(r))
    for w in (w_h, w_a, w_b, w_c):
        kin_out += list(plain(w))
    args = [*q_sym, *qd_sym, *(P[k] for k in _PARAM_NAMES)]
    for c in chans:
        args += list(b_sym[c])
    args += [*tau, force]
    groups = {
        "dynamics": upper + f_exprs,
        "energy": [big_t, big_v],
        "momentum": p_gen,
        "kinematics": kin_out,
    }
    return args, groups


# --------------------------------------------------------------------------------------------
# Code generation and caching
# --------------------------------------------------------------------------------------------
def _cache_dir() -> Path | None:
    env = os.environ.get("GIMBAL_RS_REFERENCE_CACHE")
    if env is not None and env.strip().lower() in ("", "0", "off", "no", "false"):
        return None
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    root = Path(xdg) if xdg else Path.home() / ".cache"
    return root / "gimbal_rs" / "reference"


@functools.lru_cache(maxsize=1)
def _cache_key() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        sympy_version = version("sympy")  # without importing sympy on the warm path
    except PackageNotFoundError:  # pragma: no cover - sympy vendored or renamed
        import sympy

        sympy_version = sympy.__version__
    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(sympy_version.encode())
    return h.hexdigest()[:16]


def _sources(kind: str) -> dict[str, str]:
    """Python source of each output group's function (disk-cached)."""
    import time

    cdir = _cache_dir()
    path = None if cdir is None else cdir / f"{kind}-{_cache_key()}.json"
    if path is not None and path.is_file():
        try:
            src = json.loads(path.read_text())
            if set(src) == set(_GROUPS):
                derivation_seconds[kind] = 0.0
                return {k: str(v) for k, v in src.items()}
        except (OSError, ValueError):
            pass
    import inspect

    import sympy as sp

    t0 = time.perf_counter()
    args, groups = _derive(kind)
    src = {}
    for name, exprs in groups.items():
        fn = sp.lambdify(args, exprs, modules="math", cse=True, docstring_limit=0)
        src[name] = inspect.getsource(fn)
    derivation_seconds[kind] = time.perf_counter() - t0
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            with os.fdopen(fd, "w") as fh:
                json.dump(src, fh)
            os.replace(tmp, path)
        except OSError:
            pass
    return src


@functools.cache
def _compiled(kind: str) -> dict[str, Callable[..., Any]]:
    out = {}
    for name, src in _sources(kind).items():
        ns: dict[str, Any] = {"math": math, **{k: getattr(math, k) for k in dir(math)}}
        exec(compile(src, f"<gimbal_rs.reference {kind}.{name}>", "exec"), ns)
        fns = [v for k, v in ns.items() if k.startswith("_lambdifygenerated")]
        if len(fns) != 1:  # pragma: no cover - defensive
            raise RuntimeError(f"reference: could not load the generated {kind}.{name}")
        out[name] = fns[0]
    return out


# --------------------------------------------------------------------------------------------
# Numeric evaluation
# --------------------------------------------------------------------------------------------
def _param_values(p: GimbalParams) -> list[float]:
    c = np.asarray(p.camera_offset, dtype=float).ravel()
    vals = [p.m1, p.m2, p.m3, p.mc, p.L1a, p.L1b, p.L2a, p.L2b, p.g, p.h0, *c.tolist()]
    for a in (p.I2, p.I3, p.Ic):
        vals += np.asarray(a, dtype=float).ravel().tolist()
    vals += np.asarray(p.damping, dtype=float).ravel().tolist()
    return [float(v) for v in vals]


def _d(prof: Profile, t: float) -> list[float]:
    return [float(np.asarray(x)) for x in prof.derivatives(t)]


def _base_values(base: Base, t: float) -> tuple[list[float], float]:
    """(value, rate, acceleration of each base channel, force on x) at time ``t``."""
    kind = base.kind
    if kind == "fixed":
        return [float(base.theta), 0.0, 0.0], 0.0  # type: ignore[attr-defined]
    if kind == "force":
        return _d(base.theta, t), _d(base.force, t)[0]  # type: ignore[attr-defined]
    if kind == "prescribed":
        out: list[float] = []
        for c in _CHANNELS["prescribed"]:
            out += _d(getattr(base, c), t)
        return out, 0.0
    raise InvalidParameterError(f"reference: unknown base mode {kind!r}")


def _params(params: object) -> GimbalParams:
    if not isinstance(params, GimbalParams):
        raise InvalidParameterError(
            f"params must be a gimbal_rs.GimbalParams, got {type(params).__name__}"
        )
    return params


def _base(base: object) -> Base:
    if not isinstance(base, Base):
        raise InvalidParameterError(
            f"base must be FixedBase(...), ForceDrivenBase(...) or PrescribedBase(...), got "
            f"{short(base)}"
        )
    return base


def _torque_profiles(torques: Sequence[Profile | float] | None) -> list[Profile] | None:
    if torques is None:
        return None
    if isinstance(torques, (str, bytes)) or not isinstance(torques, Iterable) \
            or (isinstance(torques, np.ndarray) and torques.ndim == 0):  # fmt: skip
        raise InvalidParameterError(
            f"torques = {short(torques)}: expected 3 profiles or numbers (rho, phi, psi)"
        )
    tq = list(torques)
    if len(tq) != 3:
        raise InvalidParameterError(f"torques: expected 3 entries (rho, phi, psi), got {len(tq)}")
    return [as_profile(x, f"torques[{k}]") for k, x in enumerate(tq)]


def _vec(name: str, v: ArrayLike, n: int) -> list[float]:
    """``n`` numbers under the one rule for arrays (``_validate.array``)."""
    what = f"{n} values ({', '.join(_QNAMES[:n])})"
    a = array(name, v, expected=what).reshape(-1)
    if a.shape != (n,):
        raise InvalidParameterError(f"{name} = {short(v)}: expected {what}, got shape {a.shape}")
    return a.tolist()


def _args(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike | None,
    t: float,
    base: Base,
    torques: list[Profile] | None,
) -> list[float]:
    n = base.n_coords
    qv = _vec("q", q, n)
    qdv = [0.0] * n if qd is None else _vec("qd", qd, n)
    tf = real("t", t)
    bv, force = _base_values(base, tf)
    tau = [0.0] * 3 if torques is None else [_d(p, tf)[0] for p in torques]
    return [*qv, *qdv, *_param_values(_params(params)), *bv, *tau, force]


def _unpack(n: int, vals: Sequence[float]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    m = np.empty((n, n))
    k = 0
    for i in range(n):
        for j in range(i, n):
            m[i, j] = m[j, i] = vals[k]
            k += 1
    return m, np.asarray(vals[k:], dtype=float)


def mass_matrix(
    params: GimbalParams, q: ArrayLike, *, t: float = 0.0, base: Base = _FIXED
) -> NDArray[np.float64]:
    """Mass matrix ``M(q, t)`` (n, n), n = ``base.n_coords``."""
    fn = _compiled(_base(base).kind)["dynamics"]
    return _unpack(base.n_coords, fn(*_args(params, q, None, t, base, None)))[0]


def forcing(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base = _FIXED,
    torques: Sequence[Profile | float] | None = None,
) -> NDArray[np.float64]:
    """Right-hand side ``f(q, q', t)`` (n,) of ``M q'' = f``."""
    fn = _compiled(_base(base).kind)["dynamics"]
    args = _args(params, q, qd, t, base, _torque_profiles(torques))
    return _unpack(base.n_coords, fn(*args))[1]


def energy(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base = _FIXED,
) -> tuple[float, float]:
    """(T, V): the total inertial kinetic energy (base motion included) and the potential."""
    fn = _compiled(_base(base).kind)["energy"]
    big_t, big_v = fn(*_args(params, q, qd, t, base, None))
    return float(big_t), float(big_v)


def momentum(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base = _FIXED,
) -> NDArray[np.float64]:
    """Generalized momenta ``dL/dq'`` (n,). In the force-driven mode the last one is the linear
    momentum of the whole gimbal along i, ``sum m_i v_i . i``."""
    fn = _compiled(_base(base).kind)["momentum"]
    return np.asarray(fn(*_args(params, q, qd, t, base, None)), dtype=float)


def kinematics(
    params: GimbalParams,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    t: float = 0.0,
    base: Base = _FIXED,
) -> dict[str, NDArray[np.float64]]:
    """Positions ``p1 p2 p3 pc`` and velocities ``v1 v2 v3 vc`` (3,), rotation matrices
    ``R_H R_A R_B R_C`` (3, 3) and body-frame angular velocities ``w_H w_A w_B w_C`` (3,), each
    in its own frame, from the reference's symbolic expressions."""
    fn = _compiled(_base(base).kind)["kinematics"]
    v = np.asarray(fn(*_args(params, q, qd, t, base, None)), dtype=float)
    out: dict[str, NDArray[np.float64]] = {}
    k = 0
    for name in ("p1", "p2", "p3", "pc", "v1", "v2", "v3", "vc"):
        out[name] = v[k : k + 3]
        k += 3
    for name in ("R_H", "R_A", "R_B", "R_C"):
        out[name] = v[k : k + 9].reshape(3, 3)
        k += 9
    for name in ("w_H", "w_A", "w_B", "w_C"):
        out[name] = v[k : k + 3]
        k += 3
    return out


def rhs(
    params: GimbalParams,
    base: Base = _FIXED,
    torques: Sequence[Profile | float] | None = None,
) -> Callable[[float, NDArray[np.float64]], NDArray[np.float64]]:
    """``fun(t, y)`` for ``scipy.integrate.solve_ivp`` with ``y = [q, q']``: returns
    ``[q', M^-1 f]``."""
    fn = _compiled(_base(base).kind)["dynamics"]
    n = base.n_coords
    pv = _param_values(_params(params))
    tq = _torque_profiles(torques)

    def fun(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        y = np.asarray(y, dtype=float)
        bv, force = _base_values(base, float(t))
        tau = [0.0] * 3 if tq is None else [_d(p, float(t))[0] for p in tq]
        m, f = _unpack(n, fn(*y[:n].tolist(), *y[n:].tolist(), *pv, *bv, *tau, force))
        return np.concatenate([y[n:], np.linalg.solve(m, f)])

    return fun
