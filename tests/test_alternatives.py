"""The benchmarks' alternatives (benches/alternatives.py) compute the same gimbal as gimbal_rs.

Speed is only worth comparing between programs that solve the same equations the same way, so:
the numpy, scalar-Python and numba right-hand sides must agree with ``gimbal_rs.mass_matrix`` and
``gimbal_rs.forcing`` at random states and parameters (fixed base, with a tilt), and the numba
Dormand-Prince loop must take scipy RK45's steps exactly.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import gimbal_rs
from gimbal_rs import FixedBase, GimbalParams

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches"))
import alternatives as alt  # noqa: E402

N_STATES = 50
RTOL = 1e-12


def _spd_inertia(rng: np.random.Generator, scale: float) -> np.ndarray:
    s = rng.uniform(0.05, 1.0, 3) * scale
    d = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    qm, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return qm @ np.diag(d) @ qm.T


def _cases(seed: int):
    rng = np.random.default_rng(seed)
    for i in range(N_STATES):
        point_mass = i % 3 == 0
        params = GimbalParams(
            m2=rng.uniform(0.1, 1.0),
            m3=rng.uniform(0.1, 1.0),
            mc=rng.uniform(0.2, 1.5),
            L1a=rng.uniform(0.03, 0.25),
            L1b=rng.uniform(0.03, 0.25),
            L2a=rng.uniform(0.03, 0.25),
            L2b=rng.uniform(0.03, 0.25),
            g=rng.uniform(1.0, 20.0),
            camera_offset=rng.uniform(-0.1, 0.1, 3),
            I2=np.zeros((3, 3)) if point_mass else _spd_inertia(rng, 1e-4),
            I3=np.zeros((3, 3)) if point_mass else _spd_inertia(rng, 1e-4),
            Ic=np.zeros((3, 3)) if point_mass else _spd_inertia(rng, 1e-3),
            damping=rng.uniform(0.0, 0.05, 3),
        )
        theta = float(rng.uniform(-1.0, 1.0))
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-10.0, 10.0, 3)
        yield params, theta, q, qd


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(np.abs(a - b) <= RTOL * max(1.0, float(np.abs(b).max()))))


def test_numpy_model_matches_gimbal_rs():
    for params, theta, q, qd in _cases(1):
        base = FixedBase(theta=theta)
        M = gimbal_rs.mass_matrix(params, q, base=base)
        f = gimbal_rs.forcing(params, q, qd, base=base)
        P = alt.pack_params(params, theta)
        assert _close(alt.numpy_mass_matrix(P, q), M)
        assert _close(alt.numpy_forcing(P, q, qd), f)
        y = np.concatenate([q, qd])
        expect = np.concatenate([qd, np.linalg.solve(M, f)])
        assert _close(alt.numpy_rhs(params, theta)(0.0, y), expect)
        assert _close(alt.scalar_rhs(params, theta)(0.0, y), expect)


def test_reference_rhs_is_the_sympy_reference():
    pytest.importorskip("sympy")
    from gimbal_rs import reference

    params, theta, q, qd = next(_cases(2))
    y = np.concatenate([q, qd])
    got = alt.reference_rhs(params, theta)(0.0, y)
    want = reference.rhs(params, FixedBase(theta=theta))(0.0, y)
    assert np.array_equal(np.asarray(got), np.asarray(want))
    M = gimbal_rs.mass_matrix(params, q, base=FixedBase(theta=theta))
    f = gimbal_rs.forcing(params, q, qd, base=FixedBase(theta=theta))
    assert _close(np.asarray(got)[3:], np.linalg.solve(M, f))


@pytest.mark.slow
def test_numba_model_matches_gimbal_rs():
    pytest.importorskip("numba")
    for params, theta, q, qd in _cases(3):
        base = FixedBase(theta=theta)
        P = alt.pack_params(params, theta)
        M, f = alt.numba_mass_forcing(P, q, qd)
        assert _close(M, gimbal_rs.mass_matrix(params, q, base=base))
        assert _close(f, gimbal_rs.forcing(params, q, qd, base=base))


@pytest.mark.slow
def test_numba_dopri5_takes_scipy_rk45_steps():
    """Same tableau, initial step, error norm and step control as scipy: same step counts and
    the same solution to rounding (the motion is chaotic, so compare over one second)."""
    pytest.importorskip("numba")
    pytest.importorskip("scipy")
    y0 = np.array([0.3, 0.5, 0.2, 0.0, 0.0, 0.0])
    te = np.linspace(0.0, 1.0, 11)
    sol = alt.scipy_solve(alt.numpy_rhs(), y0, (0.0, 1.0), te, rtol=1e-6, atol=1e-9)
    Y, stats = alt.dopri5(None, y0, (0.0, 1.0), te, rtol=1e-6, atol=1e-9)
    assert stats["status"] == 0
    assert stats["nfev"] == sol.nfev
    np.testing.assert_allclose(Y, sol.y.T, rtol=0, atol=1e-9)
    # and the numba Monte Carlo kernel gives the same final state
    finals, status, nfev = alt.monte_carlo_numba(None, y0[None, :], 1.0)
    assert status[0] == 0 and nfev[0] == sol.nfev
    np.testing.assert_allclose(finals[0], sol.y[:, -1], rtol=0, atol=1e-9)


def test_pack_params_defaults_match_gimbal_params():
    assert np.array_equal(alt.pack_params(None), alt.pack_params(GimbalParams()))
