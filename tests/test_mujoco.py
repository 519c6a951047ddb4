"""The MuJoCo model of the gimbal (benches/mujoco_gimbal.py) agrees with gimbal_rs on the
balanced release, so the benchmark against it compares the same physics."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches"))

import mujoco_gimbal as mg  # noqa: E402

import gimbal_rs as g  # noqa: E402


def test_mujoco_and_gimbal_rs_agree_on_the_balanced_release():
    p = g.GimbalParams.balanced()
    q0, qd0 = [0.3, 0.5, 0.2], [1.0, 0.5, -0.8]
    te = np.linspace(0, 5, 26)
    r = g.simulate(p, q0, qd0, (0, 5), t_eval=te, rtol=1e-12, atol=1e-14, method="DOP853")
    qm = mg.trajectory(p, q0, qd0, te, 1e-3)
    assert np.max(np.abs(r.q)) > 1.0  # the motion is not small
    # RK4 at 1 ms is accurate to ~1e-9 rad here: the two models are the same physics.
    np.testing.assert_allclose(qm, r.q, rtol=0, atol=1e-8)
    # And the MuJoCo error falls like dt^4 (it is the integrator's, not a model difference).
    e1 = np.max(np.abs(mg.trajectory(p, q0, qd0, te, 1e-2) - r.q))
    e2 = np.max(np.abs(mg.trajectory(p, q0, qd0, te, 5e-3) - r.q))
    assert 10 < e1 / e2 < 22
