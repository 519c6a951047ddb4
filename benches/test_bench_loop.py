"""One loop analysis (gimbal_rs.control.analyze, issue 25): the shipped stabilised study's
follow-mode loop (the balanced preset at phi = 90 deg, 1 kHz, gravity feed-forward, its motors)
linearised, discretised and closed, with every figure analyze computes (all-axes gain and phase
margins certified on the closed loop's eigenvalues, three loop-at-a-time margins, the multi-loop
disk margin, the bandwidth). Group ``loop``; the target is 10 ms. Times are recorded, never
asserted."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_rs import control
from gimbal_rs.studies import loader

pytest.importorskip("control")


def _problem():
    v = loader.load("stabilised").variants[0]
    return v.params, v.motors, v.controller, np.asarray(v.q0, dtype=float)


@pytest.mark.benchmark(group="loop")
def test_analyze_the_stabilised_loop(benchmark):
    params, motors, controller, q = _problem()
    la = benchmark(control.analyze, params, motors, controller, q)
    assert la.stable
    benchmark.extra_info.update(label="analyze, stabilised follow loop at 1 kHz",
                                gain_margin_db=la.gain_margin, phase_margin_deg=la.phase_margin,
                                disk_margin=la.disk_margin, bandwidth_hz=la.bandwidth)  # fmt: skip
