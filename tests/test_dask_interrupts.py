"""Interrupted and failed Monte Carlo runs keep their finished samples: a chunked or Dask run
stopped part-way merges its finished chunks with rows for the samples never run, whatever the
study draws (parameters, motor and controller numbers, trajectories), and a Dask worker's
failure (KilledWorker, a lost cluster, a worker that cannot run the core) is a typed
ClusterError holding the finished samples."""

from __future__ import annotations

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs import montecarlo as mc
from gimbal_rs.errors import ClusterError, GimbalError
from gimbal_rs.montecarlo import runners

# A local cluster's sockets and ports (shared machine): not this module's concern.
pytestmark = [
    pytest.mark.filterwarnings("ignore::ResourceWarning"),
    pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning"),
    pytest.mark.filterwarnings("ignore:.*Port .* is already in use.*:UserWarning"),
]
BAL = g.GimbalParams.balanced()
NOT_RUN = mc.STATUS["not_run"]
# A short motors-on study whose controller gain (and a parameter) is drawn per sample.
STUDY = {
    "t_end": 0.05,
    "seed": 5,
    "initial": mc.Initial(mode="given", q=[0.0, 0.5, 0.0]),
    "motors": control.Motor(torque_limit=1.0),
    "controller": control.JointPID(kp=2.0, kd=0.1, reference=[0.0, 0.5, 0.0]),
    "vary": {"controller.kp": mc.uniform(1.0, 3.0), "mc": mc.normal(0.8, 0.02),
             "motors.phi.viscous": mc.uniform(0.0, 1e-3)},
}  # fmt: skip


def _stop_after(k: int):
    def cb(done: int, total: int) -> None:
        if done >= k:
            raise KeyboardInterrupt

    return cb


def _check_partial(r: mc.MonteCarloResult, n: int, **study: object) -> None:
    """``r`` holds n rows; its finished ones are exactly an uninterrupted run's, every drawn
    column included; the others are not run and draw nothing."""
    assert len(r) == n and r.interrupted
    st = r["status"]
    done = st == 0
    assert done.any() and (st == NOT_RUN).any() and set(np.unique(st)) <= {0, NOT_RUN}
    np.testing.assert_array_equal(r["sample"], np.arange(n))
    full = mc.monte_carlo(BAL, n, **{**STUDY, **study})  # type: ignore[arg-type]
    for name in ("param.controller.kp", "param.mc", "param.motors.phi.viscous",
                 "camera_jitter_rms", "torque_rms_phi"):  # fmt: skip
        np.testing.assert_array_equal(r[name][done], full[name][done], err_msg=name)
        assert np.all(np.isnan(r[name][~done])), name
    if full.trajectories is not None:
        assert r.trajectories is not None and r.trajectories.shape == full.trajectories.shape
        np.testing.assert_array_equal(r.trajectories[done], full.trajectories[done])
        assert np.all(np.isnan(r.trajectories[~done]))
    assert all(m.startswith("not run") for m in r["message"][~done])


@pytest.mark.parametrize("record", [False, True])
def test_interrupted_chunked_run_keeps_drawn_controller_numbers(record):
    kw = {"t_eval": np.linspace(0.0, 0.05, 4), "trajectories": True} if record else {}
    with pytest.raises(mc.MonteCarloInterrupted) as exc:
        mc.monte_carlo(BAL, 6, chunk_size=2, threads=1, progress=_stop_after(2),
                       **STUDY, **kw)  # type: ignore[arg-type]  # fmt: skip
    _check_partial(exc.value.result, 6, **kw)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                            dashboard_address=":0") as c:  # fmt: skip
        yield c


def test_interrupted_dask_run_keeps_drawn_controller_numbers(client):
    with pytest.raises(mc.MonteCarloInterrupted) as exc:
        mc.monte_carlo(BAL, 6, client=client, chunk_size=2, progress=_stop_after(2),
                       **STUDY)  # type: ignore[arg-type]  # fmt: skip
    _check_partial(exc.value.result, 6)


def test_a_worker_that_cannot_run_the_core_is_a_cluster_error(client, monkeypatch):
    real = runners._run_chunk

    def broken(spec, seed, start, stop, threads):
        if start >= 2:  # the first chunk runs; the others find no core on their worker
            raise ModuleNotFoundError("No module named 'gimbal_rs'")
        return real(spec, seed, start, stop, threads)

    monkeypatch.setattr(runners, "_run_chunk", broken)
    with pytest.raises(ClusterError) as exc:
        mc.monte_carlo(BAL, 6, client=client, chunk_size=2, **STUDY)  # type: ignore[arg-type]
    e = exc.value
    assert isinstance(e, GimbalError)
    assert "ModuleNotFoundError" in str(e) and "same gimbal_rs" in str(e)
    r = e.result
    assert isinstance(r, mc.MonteCarloResult) and len(r) == 6
    finished = r["status"] == 0
    np.testing.assert_array_equal(np.flatnonzero(finished), [0, 1])
    assert np.all(np.isfinite(r["param.controller.kp"][finished]))


def test_the_core_refusing_a_chunk_stays_its_own_typed_error(client, monkeypatch):
    def refuse(spec, seed, start, stop, threads):
        raise g.InvalidParameterError("refused by the core")

    monkeypatch.setattr(runners, "_run_chunk", refuse)
    with pytest.raises(g.InvalidParameterError, match="refused by the core"):
        mc.monte_carlo(BAL, 4, client=client, chunk_size=2, **STUDY)  # type: ignore[arg-type]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.filterwarnings("ignore:.*[Rr]estart.*:UserWarning")
def test_killed_worker_is_a_cluster_error_that_keeps_finished_samples(monkeypatch):
    distributed = pytest.importorskip("distributed")
    dask = pytest.importorskip("dask")
    real = runners._run_chunk

    def dies(spec, seed, start, stop, threads):  # pickled by value: it runs on the worker
        import os

        if start >= 2:
            os._exit(1)  # the worker process dies, as one out of memory does
        return real(spec, seed, start, stop, threads)

    monkeypatch.setattr(runners, "_run_chunk", dies)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as cluster:  # fmt: skip
            with distributed.Client(cluster) as c:
                with pytest.raises(ClusterError) as exc:
                    mc.monte_carlo(BAL, 6, client=c, chunk_size=2,
                                   **STUDY)  # type: ignore[arg-type]  # fmt: skip
    e = exc.value
    assert "KilledWorker" in str(e) and "memory" in str(e) and "chunk_size" in str(e)
    assert isinstance(e.__cause__, distributed.KilledWorker)
    r = e.result
    assert isinstance(r, mc.MonteCarloResult) and len(r) == 6
    st = r["status"]
    assert set(np.unique(st)) <= {0, NOT_RUN} and (st == NOT_RUN).any()
    # What finished is kept, with its drawn controller gain.
    assert np.all(np.isfinite(r["param.controller.kp"][st == 0]))
    assert all("Dask worker failed" in m for m in r["message"][st == NOT_RUN])


def test_a_client_that_is_not_one_or_is_closed_is_a_typed_error():
    distributed = pytest.importorskip("distributed")
    with pytest.raises(g.InvalidParameterError, match="dask.distributed.Client"):
        mc.monte_carlo(BAL, 2, client="tcp://localhost:8786", **STUDY)  # type: ignore[arg-type]
    c = distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                           dashboard_address=":0")  # fmt: skip
    c.close()
    with pytest.raises(ClusterError, match="0 of 4 samples had finished") as exc:
        mc.monte_carlo(BAL, 4, client=c, chunk_size=2, **STUDY)  # type: ignore[arg-type]
    r = exc.value.result
    assert isinstance(r, mc.MonteCarloResult) and len(r) == 4
    assert np.all(r["status"] == NOT_RUN)
