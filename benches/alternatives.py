"""What a user writes instead of gimbal_rs: numpy, numba and sympy right-hand sides for the benches.

Three alternatives to ``gimbal_rs.simulate`` for the fixed-base gimbal of MODEL.md, each the
honest best effort of its kind:

(a) ``numpy_rhs``: a hand-written numpy right-hand side (rotation matrices, analytic Jacobians,
    ``M = sum m J^T J + Jw^T I Jw``, ``f`` from bias accelerations and gravity,
    ``np.linalg.solve``), vectorised over the bodies; ``scalar_rhs``: the same model in plain
    Python floats (faster than numpy on 3-vectors). Both for scipy's ``solve_ivp("RK45")``.
(b) numba: ``numba_accel`` (an ``@njit`` right-hand side on stack tuples, 3x3 Cholesky by hand),
    ``numba_dopri5`` (a Dormand-Prince 5(4) loop with scipy RK45's tableau, initial step, error
    norm and step-size control, dense output at ``t_eval``) and ``numba_monte_carlo`` (``prange``
    over initial conditions). ``compile_numba()`` triggers and times the JIT apart.
(c) ``reference_rhs``: the sympy reference's lambdified right-hand side
    (``gimbal_rs.reference.rhs(params, FixedBase())``), what the report's Lagrange approach becomes.

State layout everywhere: ``y = [rho, phi, psi, rho', phi', psi']``.
The parameters are packed by ``pack_params`` into one float64 vector (layout ``PACK_LAYOUT``).
This module imports gimbal_rs only where (c) needs it, so (a) and (b) work without the core.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DEFAULTS",
    "PACK_LAYOUT",
    "pack_params",
    "numpy_mass_matrix",
    "numpy_forcing",
    "numpy_rhs",
    "scalar_rhs",
    "numba_mass_forcing",
    "numba_rhs",
    "numba_accel",
    "numba_dopri5",
    "numba_monte_carlo",
    "dopri5",
    "monte_carlo_numba",
    "compile_numba",
    "reference_rhs",
    "scipy_solve",
    "RK45_TABLEAU",
]

# MODEL.md's default parameters (the unbalanced gimbal, point masses), so that (a) and (b) run
# even before the compiled core exists.
DEFAULTS: dict[str, Any] = {
    "m1": 0.35, "m2": 0.25, "m3": 0.25, "mc": 0.80,
    "L1a": 0.12, "L1b": 0.15, "L2a": 0.12, "L2b": 0.10, "Lcam": 0.12, "Hcam": 0.08,
    "g": 9.81, "h0": 0.0,
    "camera_offset": None,
    "I2": np.zeros((3, 3)), "I3": np.zeros((3, 3)), "Ic": np.zeros((3, 3)),
    "damping": np.zeros(3),
}  # fmt: skip

PACK_LAYOUT = (
    "m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "g", "theta",
    "camera_offset[3]", "I2[9]", "I3[9]", "Ic[9]", "damping[3]",
)  # fmt: skip
_N_PACK = 9 + 3 + 27 + 3


def pack_params(params: object | None = None, theta: float = 0.0) -> NDArray[np.float64]:
    """Flat float64 parameter vector (``PACK_LAYOUT``) from a ``GimbalParams`` (or anything with
    its attribute names), or MODEL.md's defaults when ``params`` is None. ``theta`` is the fixed
    base's tilt about j (rad)."""

    def get(name: str) -> Any:
        if params is None:
            return DEFAULTS[name]
        return getattr(params, name)

    c = get("camera_offset")
    if c is None:
        c = [get("Lcam") / 3.0, 0.0, get("Hcam") / 2.0]
    out = np.concatenate(
        [
            [get(k) for k in ("m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "g")],
            [theta],
            np.asarray(c, dtype=np.float64).ravel(),
            np.asarray(get("I2"), dtype=np.float64).ravel(),
            np.asarray(get("I3"), dtype=np.float64).ravel(),
            np.asarray(get("Ic"), dtype=np.float64).ravel(),
            np.asarray(get("damping"), dtype=np.float64).ravel(),
        ]
    ).astype(np.float64)
    assert out.shape == (_N_PACK,)
    return out


# ---------------------------------------------------------------------------------------------
# (a) numpy: 3x3 matrices and 3-vectors, written the way the model reads
# ---------------------------------------------------------------------------------------------


def _rx(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_I1, _I2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def _np_cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cross products along the last axis. np.cross costs about 17 us per call on small arrays in
    numpy 2.x (argument normalisation); written out it is about 1.5 us, whatever the batch."""
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


# _LOWER[b, j]: joint j moves body b (bodies motor 2, motor 3, camera; joints rho, phi, psi)
_LOWER = np.tril(np.ones((3, 3)))


class _NumpyModel:
    """M and f of the fixed-base gimbal, vectorised over the three moving bodies (motor 2, motor
    3, camera): one batched operation per step of the derivation, not one per body."""

    def __init__(self, p: NDArray[np.float64]):
        m2, m3, mc, L1a, L1b, L2a, L2b, self.g, th = p[:9]
        self.m = np.array([m2, m3, mc])
        self.sqrt_m = np.sqrt(self.m)[None, :, None]
        self.I = np.stack([p[12:21].reshape(3, 3), p[21:30].reshape(3, 3), p[30:39].reshape(3, 3)])
        self.damping = p[39:42].copy()
        self.RH = _ry(th)
        # each body's offset from its joint, in the body's own frame (A, B, C)
        self.local = np.array([[L1a, 0.0, L1b], [-L2a, 0.0, -L2b], p[9:12]])
        self.gk = np.array([0.0, 0.0, self.g])
        # Skip the rotational terms of point masses, as the Rust core does.
        self.has_inertia = bool(self.I.any())

    def terms(self, q: NDArray[np.float64], qd: NDArray[np.float64]):
        RA = self.RH @ _rz(q[0])
        RB = RA @ _rx(q[1])
        RC = RB @ _rz(q[2])
        R = np.stack([RA, RB, RC])
        axes = np.stack([self.RH[:, 2], RA[:, 0], RB[:, 2]])  # joint axes z_H, x_A, z_B
        r = (R @ self.local[:, :, None])[:, :, 0]  # r2, r3, rc: joint point to body's CoM
        pos = np.cumsum(r, axis=0)  # p2, p3, pc relative to p1
        joint = np.concatenate([np.zeros((1, 3)), pos[:2]])  # p1, p2, p3
        lever = pos[:, None, :] - joint[None, :, :]  # [body, joint, xyz]
        J = _np_cross(axes[None, :, :], lever) * _LOWER[:, :, None]  # linear Jacobian columns
        Js = (J * self.sqrt_m.transpose(1, 0, 2)).transpose(1, 0, 2).reshape(3, 9)
        M = Js @ Js.T
        # bias (q'' = 0) angular velocities and accelerations, then CoM accelerations
        av = axes * qd[:, None]
        w = np.cumsum(av, axis=0)  # w_A, w_B, w_C
        alpha = np.zeros((3, 3))
        alpha[1:] = np.cumsum(_np_cross(w[:2], av[1:]), axis=0)  # alpha_A = 0
        acc = np.cumsum(_np_cross(alpha, r) + _np_cross(w, _np_cross(w, r)), axis=0)
        F = self.m[:, None] * (acc + self.gk)  # m (a + g k): inertial force plus weight
        f = -(J @ F[:, :, None]).sum(axis=0)[:, 0]
        if self.has_inertia:
            Jw = axes[None, :, :] * _LOWER[:, :, None]  # angular Jacobian columns
            Iw = R @ self.I @ R.transpose(0, 2, 1)  # inertia tensors in the inertial frame
            M = M + (Jw @ Iw @ Jw.transpose(0, 2, 1)).sum(axis=0)
            Iw_w = (Iw @ w[:, :, None])[:, :, 0]
            T = (Iw @ alpha[:, :, None])[:, :, 0] + _np_cross(w, Iw_w)  # I alpha + w x I w
            f = f - (Jw @ T[:, :, None]).sum(axis=0)[:, 0]
        return M, f - self.damping * qd


def numpy_mass_matrix(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """M(q) (3, 3) of the fixed-base gimbal, numpy version; ``p`` from ``pack_params``."""
    return _NumpyModel(p).terms(np.asarray(q, float), np.zeros(3))[0]


def numpy_forcing(
    p: NDArray[np.float64], q: NDArray[np.float64], qd: NDArray[np.float64]
) -> NDArray[np.float64]:
    """f(q, q') (3,) of the fixed-base gimbal, numpy version."""
    return _NumpyModel(p).terms(np.asarray(q, float), np.asarray(qd, float))[1]


def numpy_rhs(
    params: object | None = None, theta: float = 0.0
) -> Callable[[float, NDArray[np.float64]], NDArray[np.float64]]:
    """``f(t, y)`` for ``solve_ivp``: ``y' = [q', M^-1 f]`` with the numpy model."""
    model = _NumpyModel(pack_params(params, theta))

    def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        M, f = model.terms(y[:3], y[3:])
        return np.concatenate([y[3:], np.linalg.solve(M, f)])

    return rhs


# ---------------------------------------------------------------------------------------------
# (b) numba: scalar arithmetic on tuples (no heap allocation in the inner loop)
# ---------------------------------------------------------------------------------------------

try:
    import numba
    from numba import njit, prange

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in the bench extra
    HAVE_NUMBA = False

import _kernel as _pykernel  # noqa: E402  (benches/ is on sys.path when the benches run)


def _jit_kernel() -> Any:
    """A second, private copy of ``_kernel`` whose functions are all ``njit(inline="always")``:
    numba resolves the calls between them through this copy's globals at compile time."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_kernel_numba", _pykernel.__file__)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, obj in list(vars(mod).items()):
        if callable(obj) and getattr(obj, "__module__", None) == "_kernel_numba":
            setattr(mod, name, njit(inline="always")(obj))
    return mod


def scalar_rhs(
    params: object | None = None, theta: float = 0.0
) -> Callable[[float, NDArray[np.float64]], NDArray[np.float64]]:
    """``f(t, y)`` for ``solve_ivp`` from the scalar kernel run as plain Python (floats and
    tuples, no numpy inside): faster than numpy on 3-vectors, what a profiling user ends with."""
    P = pack_params(params, theta).tolist()
    accel = _pykernel.accel

    def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        y0, y1, y2, y3, y4, y5 = y.tolist()
        a0, a1, a2 = accel(P, y0, y1, y2, y3, y4, y5)
        return np.array((y3, y4, y5, a0, a1, a2))

    return rhs


if HAVE_NUMBA:
    _nbk = _jit_kernel()
    _terms = _nbk.terms
    _accel = _nbk.accel

    @njit(cache=False)
    def numba_mass_forcing(P, q, qd):
        """(M (3, 3), f (3,)) at one state, numba version (for the agreement tests)."""
        Mt, ft = _terms(P, q[0], q[1], q[2], qd[0], qd[1], qd[2])
        M = np.empty((3, 3))
        M[0, 0], M[0, 1], M[0, 2] = Mt[0], Mt[1], Mt[2]
        M[1, 0], M[1, 1], M[1, 2] = Mt[1], Mt[3], Mt[4]
        M[2, 0], M[2, 1], M[2, 2] = Mt[2], Mt[4], Mt[5]
        f = np.empty(3)
        f[0], f[1], f[2] = ft
        return M, f

    @njit(cache=False)
    def numba_accel(P, y):
        """q'' (3-tuple) at state y (6,)."""
        return _accel(P, y[0], y[1], y[2], y[3], y[4], y[5])

    @njit(inline="always")
    def _rhs_into(P, y, out):
        a = numba_accel(P, y)
        out[0], out[1], out[2] = y[3], y[4], y[5]
        out[3], out[4], out[5] = a[0], a[1], a[2]

    @njit(cache=False)
    def numba_rhs(t, y, P):
        """y' (6,) as a new array: usable as a scipy right-hand side too."""
        out = np.empty(6)
        _rhs_into(P, y, out)
        return out

    @njit(inline="always")
    def _rms_scaled(v, y0, y1, rtol, atol):
        s = 0.0
        for i in range(6):
            sc = atol + max(abs(y0[i]), abs(y1[i])) * rtol
            e = v[i] / sc
            s += e * e
        return np.sqrt(s / 6.0)

    @njit(cache=False)
    def _dopri5_core(P, y0, t0, t1, t_eval, rtol, atol, A, B, C, E, Pd, max_steps, out):
        """scipy RK45's algorithm, step for step. Writes y(t_eval) into out (n_eval, 6).
        Returns (status, nfev, n_accepted, n_rejected, t_reached): status 0 done,
        -1 step size too small, -2 too many steps."""
        SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
        expo = -1.0 / 5.0
        n = 6
        K = np.empty((7, n))
        y = y0.copy()
        ytmp = np.empty(n)
        ynew = np.empty(n)
        direction = 1.0 if t1 >= t0 else -1.0
        t = t0
        _rhs_into(P, y, K[0])
        nfev = 1
        ne = t_eval.shape[0]
        ie = 0
        while ie < ne and t_eval[ie] * direction <= t0 * direction:
            out[ie, :] = y
            ie += 1
        # select_initial_step (Hairer, Norsett, Wanner II.4), as scipy does it
        d0 = 0.0
        d1 = 0.0
        for i in range(n):
            sc = atol + abs(y[i]) * rtol
            d0 += (y[i] / sc) ** 2
            d1 += (K[0, i] / sc) ** 2
        d0 = np.sqrt(d0 / n)
        d1 = np.sqrt(d1 / n)
        interval = abs(t1 - t0)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, interval)
        for i in range(n):
            ytmp[i] = y[i] + h0 * direction * K[0, i]
        _rhs_into(P, ytmp, K[1])
        nfev += 1
        d2 = 0.0
        for i in range(n):
            sc = atol + abs(y[i]) * rtol
            d2 += ((K[1, i] - K[0, i]) / sc) ** 2
        d2 = np.sqrt(d2 / n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
        h_abs = min(100.0 * h0, h1, interval)
        nacc = 0
        nrej = 0
        err = np.empty(n)
        while (t1 - t) * direction > 0.0:
            if nacc + nrej >= max_steps:
                return -2, nfev, nacc, nrej, t
            min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)
            if h_abs < min_step:
                h_abs = min_step
            accepted = False
            rejected = False
            t_new = t
            h = 0.0
            while not accepted:
                if h_abs < min_step:
                    return -1, nfev, nacc, nrej, t
                h = h_abs * direction
                t_new = t + h
                if direction * (t_new - t1) > 0.0:
                    t_new = t1
                h = t_new - t
                h_abs = abs(h)
                for s in range(1, 6):
                    for i in range(n):
                        acc = 0.0
                        for j in range(s):
                            acc += A[s, j] * K[j, i]
                        ytmp[i] = y[i] + h * acc
                    _rhs_into(P, ytmp, K[s])
                for i in range(n):
                    acc = 0.0
                    for j in range(6):
                        acc += B[j] * K[j, i]
                    ynew[i] = y[i] + h * acc
                _rhs_into(P, ynew, K[6])
                nfev += 6
                for i in range(n):
                    acc = 0.0
                    for j in range(7):
                        acc += E[j] * K[j, i]
                    err[i] = h * acc
                en = _rms_scaled(err, y, ynew, rtol, atol)
                if en < 1.0:
                    if en == 0.0:
                        factor = MAX_FACTOR
                    else:
                        factor = min(MAX_FACTOR, SAFETY * en**expo)
                    if rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    accepted = True
                else:
                    h_abs *= max(MIN_FACTOR, SAFETY * en**expo)
                    rejected = True
                    nrej += 1
            nacc += 1
            # dense output at the t_eval points inside (t, t_new]
            while ie < ne and t_eval[ie] * direction <= t_new * direction:
                x = (t_eval[ie] - t) / h
                x2 = x * x
                x3 = x2 * x
                x4 = x3 * x
                for i in range(n):
                    acc = 0.0
                    for j in range(7):
                        acc += K[j, i] * (
                            Pd[j, 0] * x + Pd[j, 1] * x2 + Pd[j, 2] * x3 + Pd[j, 3] * x4
                        )
                    out[ie, i] = y[i] + h * acc
                ie += 1
            t = t_new
            for i in range(n):
                y[i] = ynew[i]
                K[0, i] = K[6, i]
        return 0, nfev, nacc, nrej, t

    @njit(cache=False)
    def numba_dopri5(P, y0, t0, t1, t_eval, rtol, atol, A, B, C, E, Pd, max_steps):
        out = np.full((t_eval.shape[0], 6), np.nan)
        status, nfev, nacc, nrej, tr = _dopri5_core(
            P, y0, t0, t1, t_eval, rtol, atol, A, B, C, E, Pd, max_steps, out
        )
        return out, status, nfev, nacc, nrej

    @njit(cache=False, parallel=True)
    def numba_monte_carlo(P, Y0, t1, rtol, atol, A, B, C, E, Pd, max_steps):
        """Each row of Y0 (N, 6) integrated over [0, t1]; returns the final states (N, 6),
        statuses (N,) and function-evaluation counts (N,)."""
        N = Y0.shape[0]
        finals = np.empty((N, 6))
        status = np.empty(N, dtype=np.int64)
        nfev = np.empty(N, dtype=np.int64)
        te = np.array([t1])
        for k in prange(N):
            out = np.empty((1, 6))
            st, nf, na, nr, tr = _dopri5_core(
                P, Y0[k], 0.0, t1, te, rtol, atol, A, B, C, E, Pd, max_steps, out
            )
            finals[k, :] = out[0]
            status[k] = st
            nfev[k] = nf
        return finals, status, nfev


def _rk45_tableau() -> dict[str, NDArray[np.float64]]:
    from scipy.integrate._ivp.rk import RK45

    return {k: np.ascontiguousarray(getattr(RK45, k), dtype=np.float64) for k in "ABCEP"}


#: scipy RK45's Dormand-Prince tableau (A, B, C, E, P), taken from scipy so both run the same.
RK45_TABLEAU = _rk45_tableau()


def dopri5(
    params: object | None,
    y0: NDArray[np.float64],
    t_span: tuple[float, float],
    t_eval: NDArray[np.float64],
    rtol: float = 1e-6,
    atol: float = 1e-9,
    theta: float = 0.0,
    max_steps: int = 1_000_000,
    packed: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], dict[str, int]]:
    """Integrate with the numba Dormand-Prince loop; returns (y(t_eval) (n, 6), stats)."""
    T = RK45_TABLEAU
    P = pack_params(params, theta) if packed is None else packed
    out, status, nfev, nacc, nrej = numba_dopri5(
        P, np.asarray(y0, np.float64), float(t_span[0]), float(t_span[1]),
        np.asarray(t_eval, np.float64), rtol, atol, T["A"], T["B"], T["C"], T["E"], T["P"],
        max_steps,
    )  # fmt: skip
    return out, {"status": int(status), "nfev": int(nfev), "n_accepted": int(nacc),
                 "n_rejected": int(nrej)}  # fmt: skip


def monte_carlo_numba(
    params: object | None,
    Y0: NDArray[np.float64],
    t1: float,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    packed: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """``numba_monte_carlo`` with the RK45 tableau filled in; (finals, status, nfev)."""
    T = RK45_TABLEAU
    P = pack_params(params) if packed is None else packed
    return numba_monte_carlo(
        P, np.ascontiguousarray(Y0, np.float64), float(t1), rtol, atol,
        T["A"], T["B"], T["C"], T["E"], T["P"], 1_000_000,
    )  # fmt: skip


def compile_numba() -> dict[str, float]:
    """JIT-compile every numba function once; seconds spent per function (first call)."""
    P = pack_params(None)
    y = np.array([0.3, 0.5, 0.2, 0.0, 0.0, 0.0])
    out: dict[str, float] = {}
    t = time.perf_counter()
    numba_mass_forcing(P, y[:3], y[3:])
    out["mass_forcing"] = time.perf_counter() - t
    t = time.perf_counter()
    numba_rhs(0.0, y, P)
    out["rhs"] = time.perf_counter() - t
    t = time.perf_counter()
    dopri5(None, y, (0.0, 0.01), np.array([0.01]))
    out["dopri5"] = time.perf_counter() - t
    t = time.perf_counter()
    monte_carlo_numba(None, np.tile(y, (2, 1)), 0.01)
    out["monte_carlo_prange"] = time.perf_counter() - t
    return out


# ---------------------------------------------------------------------------------------------
# (c) the sympy reference, lambdified
# ---------------------------------------------------------------------------------------------


def reference_rhs(
    params: object | None = None, theta: float = 0.0
) -> Callable[[float, NDArray[np.float64]], NDArray[np.float64]]:
    """``gimbal_rs.reference.rhs(params, FixedBase(theta))``: the lambdified sympy derivation."""
    import gimbal_rs
    from gimbal_rs import reference

    p = gimbal_rs.GimbalParams() if params is None else params
    return reference.rhs(p, gimbal_rs.FixedBase(theta=theta))


def scipy_solve(
    rhs: Callable[[float, NDArray[np.float64]], NDArray[np.float64]],
    y0: NDArray[np.float64],
    t_span: tuple[float, float],
    t_eval: NDArray[np.float64] | None,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    method: str = "RK45",
) -> Any:
    """``scipy.integrate.solve_ivp`` with the benches' conventions."""
    from scipy.integrate import solve_ivp

    return solve_ivp(rhs, t_span, np.asarray(y0, np.float64), method=method, t_eval=t_eval,
                     rtol=rtol, atol=atol)  # fmt: skip


if HAVE_NUMBA:
    NUMBA_VERSION = numba.__version__
else:  # pragma: no cover
    NUMBA_VERSION = "missing"
