"""The benchmark problems and their reference solutions, shared by the pytest benches and run_all.

The release: MODEL.md's default gimbal (unbalanced, point masses) on a fixed, level base, held at
q0 = (0.3, 0.5, 0.2) rad and released from rest, integrated over 5 s at rtol = 1e-6, atol = 1e-9,
output every 0.1 s (51 points). Undamped and unbalanced, it tumbles: the motion is chaotic, and an
error of 1e-5 rad at 1 s grows to radians by 4-5 s. So every method's error is reported against a
DOP853 rtol = atol = 1e-12 solution at t = 1 s (where it measures the integrator) and at t = 5 s
(where it mostly measures the chaos); the truth itself is checked against DOP853 at 1e-13.

The Monte Carlo: N releases from rest at random angles (seeded), final state at 5 s.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

Q0 = np.array([0.3, 0.5, 0.2])
QD0 = np.zeros(3)
Y0 = np.concatenate([Q0, QD0])
T_END = 5.0
T_SPAN = (0.0, T_END)
RTOL = 1e-6
ATOL = 1e-9
T_EVAL = np.linspace(0.0, T_END, 51)
#: Output indices at which errors are reported: t = 1 s and t = 5 s.
I_1S = 10
I_END = 50
#: The tiny span for the per-call overhead: one step.
TINY_SPAN = (0.0, 1e-4)

MC_SEED = 20240501
MC_N = 256
#: Samples the slow Python-loop variants run (the first ones of the same set).
MC_N_SLOW = 16


def mc_initial_states(n: int = MC_N, seed: int = MC_SEED) -> NDArray[np.float64]:
    """(n, 6) starts at rest: rho, psi uniform in [-pi, pi), phi uniform in [0.2, 1.2] rad."""
    rng = np.random.default_rng(seed)
    y = np.zeros((n, 6))
    y[:, 0] = rng.uniform(-np.pi, np.pi, n)
    y[:, 1] = rng.uniform(0.2, 1.2, n)
    y[:, 2] = rng.uniform(-np.pi, np.pi, n)
    return y


def _truth_rhs():
    import alternatives as alt  # imported here: the memory worker uses this module without numba

    if alt.HAVE_NUMBA:
        P = alt.pack_params(None)
        return lambda t, y: alt.numba_rhs(t, y, P)
    return alt.numpy_rhs()  # pragma: no cover


@functools.cache
def truth(tol: float = 1e-12) -> NDArray[np.float64]:
    """The release by scipy DOP853 at rtol = atol = ``tol``: y(T_EVAL), shape (51, 6)."""
    import alternatives as alt

    sol = alt.scipy_solve(_truth_rhs(), Y0, T_SPAN, T_EVAL, rtol=tol, atol=tol, method="DOP853")
    assert sol.status == 0, sol.message
    return sol.y.T.copy()


def errors(Y: NDArray[np.float64]) -> dict[str, float]:
    """Largest joint-angle error (rad) against the DOP853 truth at 1 s and at 5 s."""
    ref = truth()
    Y = np.asarray(Y)
    return {
        "err_q_1s": float(np.abs(Y[I_1S, :3] - ref[I_1S, :3]).max()),
        "err_q_5s": float(np.abs(Y[I_END, :3] - ref[I_END, :3]).max()),
    }


def truth_uncertainty() -> dict[str, float]:
    """How far DOP853 at 1e-12 is from DOP853 at 1e-13: the truth's own error bar."""
    a, b = truth(1e-12), truth(1e-13)
    return {
        "err_q_1s": float(np.abs(a[I_1S, :3] - b[I_1S, :3]).max()),
        "err_q_5s": float(np.abs(a[I_END, :3] - b[I_END, :3]).max()),
    }
