"""The 5-second release (see _problem.py) by gimbal_rs.simulate and by what users write instead,
at the same tolerances, with each method's error next to its time; and per-call overheads.

Groups: ``release`` (whole runs), ``overhead`` (one call on a one-step span), ``rhs`` (one
right-hand-side evaluation called from Python). Times are recorded, never asserted.
"""

from __future__ import annotations

import _problem as pb
import alternatives as alt
import numpy as np
import pytest

import gimbal_rs

PARAMS = gimbal_rs.GimbalParams()


def _record(benchmark, label: str, Y: np.ndarray, nfev: int, **extra: object) -> None:
    benchmark.extra_info.update({"label": label, "nfev": int(nfev), **pb.errors(Y), **extra})


def _scipy_release(rhs):
    def run():
        sol = alt.scipy_solve(rhs, pb.Y0, pb.T_SPAN, pb.T_EVAL, rtol=pb.RTOL, atol=pb.ATOL)
        assert sol.status == 0
        return sol.y.T, sol.nfev

    return run


# -- release ------------------------------------------------------------------------------------


@pytest.mark.benchmark(group="release")
def test_release_gimbal_rs(benchmark, truth):
    def run():
        return gimbal_rs.simulate(
            PARAMS, pb.Q0, pb.QD0, pb.T_SPAN, t_eval=pb.T_EVAL, rtol=pb.RTOL, atol=pb.ATOL
        )

    r = benchmark(run)
    assert r.success
    Y = np.column_stack([r.q, r.qd])
    _record(benchmark, "gimbal_rs.simulate", Y, r.nfev, n_steps=r.n_accepted + r.n_rejected)


@pytest.mark.benchmark(group="release")
def test_release_gimbal_rs_all_outputs(benchmark, truth):
    """The same run with every derived output read (computed on first read, in one call)."""

    def run():
        r = gimbal_rs.simulate(
            PARAMS, pb.Q0, pb.QD0, pb.T_SPAN, t_eval=pb.T_EVAL, rtol=pb.RTOL, atol=pb.ATOL
        )
        _ = r.E
        return r

    r = benchmark(run)
    Y = np.column_stack([r.q, r.qd])
    _record(benchmark, "gimbal_rs.simulate + every derived output", Y, r.nfev)


@pytest.mark.benchmark(group="release")
def test_release_gimbal_rs_dop853(benchmark, truth):
    def run():
        return gimbal_rs.simulate(
            PARAMS, pb.Q0, pb.QD0, pb.T_SPAN, t_eval=pb.T_EVAL, rtol=pb.RTOL, atol=pb.ATOL,
            method="DOP853",
        )  # fmt: skip

    r = benchmark(run)
    assert r.success
    Y = np.column_stack([r.q, r.qd])
    _record(benchmark, "gimbal_rs.simulate(method='DOP853')", Y, r.nfev,
            n_steps=r.n_accepted + r.n_rejected)  # fmt: skip


@pytest.mark.benchmark(group="release")
def test_release_numba_dopri5(benchmark, truth, numba_compile_seconds):
    P = alt.pack_params(PARAMS)

    def run():
        return alt.dopri5(None, pb.Y0, pb.T_SPAN, pb.T_EVAL, pb.RTOL, pb.ATOL, packed=P)

    Y, st = benchmark(run)
    assert st["status"] == 0
    _record(
        benchmark, "numba @njit rhs + Dormand-Prince loop", Y, st["nfev"],
        compile_s=round(sum(numba_compile_seconds.values()), 2),
    )  # fmt: skip


@pytest.mark.benchmark(group="release")
def test_release_scipy_numba_rhs(benchmark, truth, numba_compile_seconds):
    P = alt.pack_params(PARAMS)
    numba_rhs = alt.numba_rhs
    Y, nfev = benchmark(_scipy_release(lambda t, y: numba_rhs(t, y, P)))
    _record(benchmark, "scipy RK45 + numba @njit rhs", Y, nfev)


@pytest.mark.benchmark(group="release")
def test_release_scipy_scalar(benchmark, truth):
    Y, nfev = benchmark.pedantic(_scipy_release(alt.scalar_rhs(PARAMS)), rounds=5, iterations=1)
    _record(benchmark, "scipy RK45 + plain-Python scalar rhs", Y, nfev)


@pytest.mark.benchmark(group="release")
def test_release_scipy_numpy(benchmark, truth):
    Y, nfev = benchmark.pedantic(_scipy_release(alt.numpy_rhs(PARAMS)), rounds=5, iterations=1)
    _record(benchmark, "scipy RK45 + numpy rhs (a)", Y, nfev)


@pytest.mark.benchmark(group="release")
def test_release_scipy_reference(benchmark, truth):
    pytest.importorskip("sympy")
    rhs = alt.reference_rhs(PARAMS)
    rhs(0.0, pb.Y0)  # derive (or load the cached derivation) outside the timing
    Y, nfev = benchmark.pedantic(_scipy_release(rhs), rounds=3, iterations=1)
    _record(benchmark, "scipy RK45 + sympy reference rhs (c)", Y, nfev)


# -- overhead of one call ---------------------------------------------------------------------


@pytest.mark.benchmark(group="overhead")
def test_overhead_gimbal_rs(benchmark):
    r = benchmark(gimbal_rs.simulate, PARAMS, pb.Q0, pb.QD0, pb.TINY_SPAN)
    benchmark.extra_info.update({"label": "gimbal_rs.simulate, one-step span", "nfev": r.nfev})


@pytest.mark.benchmark(group="overhead")
def test_overhead_gimbal_rs_core(benchmark):
    """The compiled core's share of the one-step call (no Python-side checks)."""
    from gimbal_rs import _core

    args = (PARAMS.to_array(), gimbal_rs.FixedBase().spec(), np.array(pb.Q0), np.array(pb.QD0),
            *pb.TINY_SPAN)  # fmt: skip
    benchmark(_core.simulate, *args)
    benchmark.extra_info.update({"label": "gimbal_rs._core.simulate, one-step span"})


@pytest.mark.benchmark(group="overhead")
def test_overhead_gimbal_rs_with_params(benchmark):
    def run():
        return gimbal_rs.simulate(gimbal_rs.GimbalParams(), pb.Q0, pb.QD0, pb.TINY_SPAN)

    r = benchmark(run)
    benchmark.extra_info.update(
        {"label": "gimbal_rs.simulate + GimbalParams(), one-step span", "nfev": r.nfev}
    )


@pytest.mark.benchmark(group="overhead")
def test_overhead_mass_matrix_forcing(benchmark):
    def run():
        return gimbal_rs.mass_matrix(PARAMS, pb.Q0), gimbal_rs.forcing(PARAMS, pb.Q0, pb.QD0)

    benchmark(run)
    benchmark.extra_info.update({"label": "gimbal_rs.mass_matrix + gimbal_rs.forcing"})


@pytest.mark.benchmark(group="overhead")
def test_overhead_mass_and_forcing(benchmark):
    benchmark(gimbal_rs.mass_and_forcing, PARAMS, pb.Q0, pb.QD0)
    benchmark.extra_info.update({"label": "gimbal_rs.mass_and_forcing (both in one call)"})


@pytest.mark.benchmark(group="overhead")
def test_overhead_model_simulate(benchmark):
    """The same one-step run on a ``gimbal_rs.Model`` built once (issue 23's handle)."""
    model = gimbal_rs.Model(PARAMS)
    q0, qd0 = np.array(pb.Q0), np.array(pb.QD0)
    r = benchmark(model.simulate, q0, qd0, pb.TINY_SPAN)
    benchmark.extra_info.update({"label": "Model.simulate (built once), one-step span",
                                 "nfev": r.nfev})  # fmt: skip


@pytest.mark.benchmark(group="overhead")
def test_overhead_model_mass_and_forcing(benchmark):
    model = gimbal_rs.Model(PARAMS)
    q0, qd0 = np.array(pb.Q0), np.array(pb.QD0)
    benchmark(model.mass_and_forcing, q0, qd0)
    benchmark.extra_info.update({"label": "Model.mass_and_forcing (built once)"})


@pytest.mark.benchmark(group="overhead")
def test_overhead_scipy(benchmark, numba_compile_seconds):
    P = alt.pack_params(PARAMS)
    numba_rhs = alt.numba_rhs

    def run():
        return alt.scipy_solve(lambda t, y: numba_rhs(t, y, P), pb.Y0, pb.TINY_SPAN, None)

    sol = benchmark(run)
    benchmark.extra_info.update({"label": "scipy solve_ivp RK45 (numba rhs), one-step span",
                                 "nfev": sol.nfev})  # fmt: skip


@pytest.mark.benchmark(group="overhead")
def test_overhead_numba_dopri5(benchmark, numba_compile_seconds):
    P = alt.pack_params(PARAMS)
    te = np.array([pb.TINY_SPAN[1]])

    def run():
        return alt.dopri5(None, pb.Y0, pb.TINY_SPAN, te, pb.RTOL, pb.ATOL, packed=P)

    _, st = benchmark(run)
    benchmark.extra_info.update(
        {"label": "numba Dormand-Prince, one-step span", "nfev": st["nfev"]}
    )


# -- one right-hand side from Python ----------------------------------------------------------

_Y = np.array([0.3, 0.5, 0.2, 1.1, -0.7, 2.3])


@pytest.mark.benchmark(group="rhs")
def test_rhs_numpy(benchmark):
    benchmark(alt.numpy_rhs(PARAMS), 0.0, _Y)
    benchmark.extra_info["label"] = "numpy rhs (a)"


@pytest.mark.benchmark(group="rhs")
def test_rhs_scalar(benchmark):
    benchmark(alt.scalar_rhs(PARAMS), 0.0, _Y)
    benchmark.extra_info["label"] = "plain-Python scalar rhs"


@pytest.mark.benchmark(group="rhs")
def test_rhs_reference(benchmark):
    pytest.importorskip("sympy")
    rhs = alt.reference_rhs(PARAMS)
    rhs(0.0, _Y)
    benchmark(rhs, 0.0, _Y)
    benchmark.extra_info["label"] = "sympy reference rhs (c)"


@pytest.mark.benchmark(group="rhs")
def test_rhs_numba_from_python(benchmark, numba_compile_seconds):
    P = alt.pack_params(PARAMS)
    benchmark(alt.numba_rhs, 0.0, _Y, P)
    benchmark.extra_info["label"] = "numba rhs called from Python"
