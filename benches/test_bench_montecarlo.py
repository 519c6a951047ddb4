"""Many 5-second releases from random starts (see _problem.py): throughput in samples per second.

gimbal_rs (its ``monte_carlo`` when it exists, and a loop of ``simulate`` calls on one and two
Python threads, which works because ``simulate`` releases the GIL) against numba's ``prange``
and against a Python loop over scipy. The slow scipy loops run the first ``MC_N_SLOW`` samples
of the same set; every row records its mean function evaluations per sample, so that a subset of
easier or harder samples would show. Times are recorded, never asserted.
"""

from __future__ import annotations

import importlib
from concurrent.futures import ThreadPoolExecutor

import _problem as pb
import alternatives as alt
import numpy as np
import pytest

import gimbal_rs

PARAMS = gimbal_rs.GimbalParams()
Y0S = pb.mc_initial_states()
T1 = np.array([pb.T_END])


def _record(benchmark, label: str, n: int, threads: int, nfev: float) -> None:
    benchmark.extra_info.update(
        {"label": label, "samples": n, "threads": threads, "mean_nfev": float(nfev)}
    )


def _simulate_one(y0: np.ndarray) -> tuple[np.ndarray, int]:
    r = gimbal_rs.simulate(PARAMS, y0[:3], y0[3:], pb.T_SPAN, t_eval=T1, rtol=pb.RTOL, atol=pb.ATOL)
    return r.q[-1], r.nfev


def _mc_module():
    """gimbal_rs's Monte Carlo module, or a skip naming what is missing."""
    try:
        return importlib.import_module("gimbal_rs.montecarlo")
    except ImportError:
        pytest.skip(
            "gimbal_rs.montecarlo does not exist yet (the Monte Carlo issue); the simulate loops "
            "below stand in for it"
        )


@pytest.mark.benchmark(group="monte_carlo")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_gimbal_rs_run_batch(benchmark, threads):
    """The same releases through the core's batch runner (statistics at every step)."""
    mc = _mc_module()
    if not hasattr(mc, "run_batch"):
        pytest.skip("gimbal_rs.montecarlo.run_batch does not exist")

    def run():
        return mc.run_batch(PARAMS, Y0S[:, :3], Y0S[:, 3:], t_end=pb.T_END, rtol=pb.RTOL,
                            atol=pb.ATOL, threads=threads)  # fmt: skip

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, f"gimbal_rs.montecarlo.run_batch, {threads} thread(s)", len(Y0S), threads,
            res["nfev"].mean())  # fmt: skip


@pytest.mark.benchmark(group="monte_carlo")
def test_mc_gimbal_rs_run_batch_scalar(benchmark):
    """The same batch on the scalar engine (one sample at a time): what the SIMD lanes gain."""
    mc = _mc_module()

    def run():
        return mc.run_batch(PARAMS, Y0S[:, :3], Y0S[:, 3:], t_end=pb.T_END, rtol=pb.RTOL,
                            atol=pb.ATOL, threads=1, engine="scalar")  # fmt: skip

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, "gimbal_rs.montecarlo.run_batch, engine='scalar', 1 thread", len(Y0S), 1,
            res["nfev"].mean())  # fmt: skip


@pytest.mark.benchmark(group="monte_carlo_hand_shake")
def test_mc_gimbal_rs_monte_carlo_scalar(benchmark):
    """The hand-shake study on the scalar engine, for the lanes' gain."""
    n = pb.MC_N
    balanced = gimbal_rs.GimbalParams.balanced()

    def run():
        return gimbal_rs.monte_carlo(balanced, n, seed=1, t_end=pb.T_END, rtol=pb.RTOL,
                                     atol=pb.ATOL, threads=1, engine="scalar")  # fmt: skip

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, "gimbal_rs.monte_carlo (hand shake), engine='scalar', 1 thread", n, 1,
            res["nfev"].mean())  # fmt: skip


@pytest.mark.benchmark(group="monte_carlo_hand_shake")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_gimbal_rs_monte_carlo(benchmark, threads):
    """The study the Monte Carlo exists for: the balanced preset held by a hand (default hand
    shake, unpowered damping, start at equilibrium), 5 s each. No alternative runs this one."""
    mc = _mc_module()
    fn = getattr(gimbal_rs, "monte_carlo", None) or getattr(mc, "monte_carlo", None)
    if fn is None:
        pytest.skip("gimbal_rs.monte_carlo does not exist yet")
    n = pb.MC_N
    balanced = gimbal_rs.GimbalParams.balanced()

    def run():
        return fn(balanced, n, seed=1, t_end=pb.T_END, rtol=pb.RTOL, atol=pb.ATOL,
                  threads=threads)  # fmt: skip

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, f"gimbal_rs.monte_carlo (hand shake), {threads} thread(s)", n, threads,
            res["nfev"].mean())  # fmt: skip


@pytest.mark.benchmark(group="monte_carlo")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_gimbal_rs_simulate_loop(benchmark, threads):
    def run():
        if threads == 1:
            return [_simulate_one(y) for y in Y0S]
        with ThreadPoolExecutor(threads) as ex:
            return list(ex.map(_simulate_one, Y0S))

    out = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    nfev = np.mean([o[1] for o in out])
    how = "a loop" if threads == 1 else f"{threads} Python threads"
    _record(benchmark, f"gimbal_rs.simulate in {how}", len(Y0S), threads, nfev)


@pytest.mark.benchmark(group="monte_carlo")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_numba_prange(benchmark, threads, numba_compile_seconds):
    import numba

    P = alt.pack_params(PARAMS)
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        finals, status, nfev = benchmark.pedantic(
            alt.monte_carlo_numba, args=(None, Y0S, pb.T_END, pb.RTOL, pb.ATOL, P),
            rounds=3, iterations=1, warmup_rounds=1,
        )  # fmt: skip
    finally:
        numba.set_num_threads(before)
    assert (status == 0).all()
    _record(benchmark, f"numba prange, {threads} thread(s)", len(Y0S), threads, nfev.mean())


def _scipy_loop(rhs, n: int):
    def run():
        nf = []
        for y0 in Y0S[:n]:
            sol = alt.scipy_solve(rhs, y0, pb.T_SPAN, T1, rtol=pb.RTOL, atol=pb.ATOL)
            nf.append(sol.nfev)
        return nf

    return run


@pytest.mark.benchmark(group="monte_carlo")
def test_mc_scipy_numba_rhs(benchmark, numba_compile_seconds):
    P = alt.pack_params(PARAMS)
    f = alt.numba_rhs
    n = 4 * pb.MC_N_SLOW
    nf = benchmark.pedantic(_scipy_loop(lambda t, y: f(t, y, P), n), rounds=1, iterations=1)
    _record(benchmark, "Python loop over scipy RK45 + numba rhs", n, 1, np.mean(nf))


@pytest.mark.benchmark(group="monte_carlo")
def test_mc_scipy_scalar(benchmark):
    n = pb.MC_N_SLOW
    nf = benchmark.pedantic(_scipy_loop(alt.scalar_rhs(PARAMS), n), rounds=1, iterations=1)
    _record(benchmark, "Python loop over scipy RK45 + scalar rhs", n, 1, np.mean(nf))


@pytest.mark.benchmark(group="monte_carlo")
def test_mc_scipy_numpy(benchmark):
    n = pb.MC_N_SLOW
    nf = benchmark.pedantic(_scipy_loop(alt.numpy_rhs(PARAMS), n), rounds=1, iterations=1)
    _record(benchmark, "Python loop over scipy RK45 + numpy rhs (a)", n, 1, np.mean(nf))


# -- The Rust engine's own studies (benches/core.rs `montecarlo_5s`), from Python -----------------
# The same samples as the criterion rows `release_run_samples_threads/N` and
# `hand_shake_study_threads/N`, so that run_all.py can print the Python-over-Rust ratio on one
# study: what the Python layer (spec, GIL release, polling, the results table) costs.


def _core_rs_release_starts(n: int = 256) -> np.ndarray:
    """benches/core.rs `batch_starts`: a deterministic grid of starts, at rest."""
    u = np.arange(n) / n
    return np.stack([0.6 * u - 0.3, 0.2 + 0.6 * ((7.0 * u) % 1.0), 0.4 * ((13.0 * u) % 1.0)], 1)


@pytest.mark.benchmark(group="monte_carlo_vs_rust")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_core_rs_release_from_python(benchmark, threads):
    """core.rs `release_run_samples_threads`: 256 fixed-base releases, default tolerances."""
    mc = _mc_module()
    q0 = _core_rs_release_starts()

    def run():
        return mc.run_batch(gimbal_rs.GimbalParams(), q0, t_end=5.0, threads=threads)

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, f"run_batch on core.rs's releases, {threads} thread(s)", len(q0), threads,
            res["nfev"].mean())  # fmt: skip
    benchmark.extra_info["rust_row"] = f"montecarlo_5s/release_run_samples_threads/{threads}"


@pytest.mark.benchmark(group="monte_carlo_vs_rust")
@pytest.mark.parametrize("threads", [1, 2])
def test_mc_core_rs_hand_shake_from_python(benchmark, threads):
    """core.rs `hand_shake_study_threads`: the balanced preset with 0.01 N m s/rad on every
    joint, the default hand shake, at rest in equilibrium, seed 7, 256 samples."""
    mc = _mc_module()
    params = gimbal_rs.GimbalParams.balanced().replace(damping=(0.01, 0.01, 0.01))

    def run():
        return mc.monte_carlo(params, 256, seed=7, t_end=5.0, damping=None, threads=threads)

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, f"monte_carlo on core.rs's hand shake, {threads} thread(s)", 256, threads,
            res["nfev"].mean())  # fmt: skip
    benchmark.extra_info["rust_row"] = f"montecarlo_5s/hand_shake_study_threads/{threads}"


# -- Monte Carlo with the motors on (issue 13) ---------------------------------------------------
# The shipped mc_stabilised study's designs (1 kHz follow-mode attitude controller, the default
# random hand, 5 s): its balanced design with the motors on and off, on the lanes and on the scalar
# engine. The target is samples per second per core with the motors on.


def _stabilised_design(label: str):
    from gimbal_rs import montecarlo_cli

    cfg = montecarlo_cli.load_config("mc_stabilised")
    d = next(d for d in cfg.designs if d.label == label)
    return cfg, d


@pytest.mark.benchmark(group="monte_carlo_motors")
@pytest.mark.parametrize(
    "label,threads,engine",
    [
        ("balanced, motors on", 1, "lanes"),
        ("balanced, motors on", 2, "lanes"),
        ("balanced, motors on", 1, "scalar"),
        ("balanced, motors off", 1, "lanes"),
    ],
)
def test_mc_stabilised(benchmark, label, threads, engine):
    cfg, d = _stabilised_design(label)
    n = 32 if engine == "scalar" else 64

    def run():
        return gimbal_rs.monte_carlo(d.params, n, seed=cfg.seed, disturbance=cfg.disturbance,
                                     vary=d.vary, initial=cfg.initial, motors=d.motors,
                                     controller=d.controller, threads=threads, engine=engine,
                                     **cfg.options)  # fmt: skip

    res = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=1)
    assert res.ok.all()
    _record(benchmark, f"mc_stabilised '{label}', engine='{engine}'", n, threads,
            res["nfev"].mean())  # fmt: skip
