"""The auto-tune (gimbal_rs.control.tune, issue 25): 40 CMA-ES generations x 200 hands of 1.5 s
on the shipped stabilised study's follow loop (balanced preset, phi = 90 deg, 1 kHz, gravity
feed-forward, its motors), kp and kd free; the issue's target is a minute on this 2-core
machine. Group ``tune``. One round (a tune is long); where the time goes is recorded beside it:
the motors-on batch of 200 hands (samples/s) on all cores and on one (a generation's
candidates run on lanes of one thread each), scored by the core's ``attitude_error_rms``
column, and one ``analyze``. Times are recorded, never asserted."""

from __future__ import annotations

import importlib
import time

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs.studies import loader

pytest.importorskip("cma")
pytest.importorskip("control")
tune_mod = importlib.import_module("gimbal_rs.control.tune")

FREE = {"kp": (5.0, 400.0), "kd": (0.05, 10.0)}
N, ITERATIONS, T_END = 200, 40, 1.5


def _problem():
    v = loader.load("stabilised").variants[0]
    return v.params, v.motors, v.controller


@pytest.mark.benchmark(group="tune")
def test_tune_40_generations_200_hands(benchmark):
    params, motors, controller = _problem()
    res = benchmark.pedantic(control.tune, args=(params, motors, controller),
                             kwargs=dict(free=FREE, n=N, t_end=T_END, iterations=ITERATIONS),
                             rounds=1, iterations=1)  # fmt: skip
    assert res.feasible and res.fresh["tuned"].jitter < res.fresh["initial"].jitter
    # where the time goes: one candidate's parts (a batch of the hands, scored by the core's
    # attitude_error_rms column: no trajectories)
    scorer = tune_mod._Scorer(params, motors, tune_mod.hands(g.DisturbanceModel.default(), N, 0),
                              np.asarray(tune_mod.START_POSE), T_END, None)  # fmt: skip
    t0 = time.perf_counter()
    r = scorer._run(controller, None)
    t1 = time.perf_counter()
    # a generation's candidates run on lanes of one thread each (control.tune._lanes)
    scorer._run(controller, 1)
    t1b = time.perf_counter()
    assert r.ok.all() and np.isfinite(r["attitude_error_rms"]).all()
    control.analyze(params, motors, controller, tune_mod.START_POSE)
    t3 = time.perf_counter()
    benchmark.extra_info.update(
        label=f"tune, {ITERATIONS} generations x {N} hands of {T_END:g} s",
        evaluations=len(res.candidates), samples=N * len(res.candidates),
        batch_seconds=t1 - t0, batch_samples_per_second=N / (t1 - t0),
        lane_batch_seconds=t1b - t1,
        analyze_seconds=t3 - t1b,
        tuned_kp=res.gains["kp"], tuned_kd=res.gains["kd"],
        jitter_tuned_deg=res.fresh["tuned"].jitter, jitter_initial_deg=res.fresh["initial"].jitter,
        jitter_baseline_deg=res.fresh["baseline"].jitter,
    )
