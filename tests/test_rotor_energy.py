"""A rigid motor's rotor is part of the system's kinetic energy: its armature J sits on M's
diagonal (docs/MODEL.md, "Motors"), so T, and E = T + V, carry J q'^2 / 2 for it, in
``simulate`` and in Monte Carlo's ``energy_change_max``. Without it, an undamped, unpowered
gimbal with heavy rotors would seem to gain or lose energy that its equations conserve."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control

P = g.GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10])  # nose-heavy: gravity loads
FREE = dataclasses.replace(P, damping=(0.0, 0.0, 0.0))
Q0, QD0 = np.array([0.1, 1.2, 0.3]), np.array([0.5, -0.3, 0.2])
J = (2e-4, 1e-4, 5e-5)  # rotors heavy enough that their energy is far above the tolerance


def _rotors(**kw: object) -> list[control.Motor]:
    return [control.Motor(armature=j, **kw) for j in J]  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_an_undamped_unpowered_gimbal_with_rigid_rotors_conserves_its_energy(method: str) -> None:
    res = g.simulate(FREE, Q0, QD0, (0.0, 0.4), motors=_rotors(), method=method,
                     t_eval=np.linspace(0.0, 0.4, 21), rtol=1e-11, atol=1e-12)  # fmt: skip
    assert res.status == 0
    assert res.energy_drift < 1e-9 * abs(res.E[0])
    # The rotors' part is J q'^2 / 2 exactly: the same run's bodies alone are what the model
    # without motors reports for the same states.
    bare = g.Model(FREE)
    states = zip(res.q, res.qd, strict=True)
    bodies = np.array([bare.simulate(q, qd, (0.0, 0.0)).T[0] for q, qd in states])
    rotors = 0.5 * res.qd[:, :3] ** 2 @ np.array(J)
    np.testing.assert_allclose(res.T, bodies + rotors, rtol=1e-13, atol=1e-15)
    # ... and leaving it out would show a drift far above the integration's.
    assert np.ptp(res.E - rotors) > 1e3 * res.energy_drift


def test_a_monte_carlo_sample_counts_its_rotors_energy_as_simulate_does() -> None:
    q0 = np.array([Q0, Q0 + 0.05, Q0 - 0.05])
    mc = g.montecarlo.run_batch(FREE, q0, np.tile(QD0, (3, 1)), motors=_rotors(), t_end=0.4,
                                rtol=1e-11, atol=1e-12, threads=1)  # fmt: skip
    assert mc.ok.all()
    drift = np.asarray(mc["energy_change_max"])
    for k in range(3):
        res = g.simulate(FREE, q0[k], QD0, (0.0, 0.4), motors=_rotors(), rtol=1e-11, atol=1e-12,
                         t_eval=None)  # fmt: skip
        steps = np.max(np.abs(res.E - res.E[0]))
        assert drift[k] == pytest.approx(steps, rel=1e-6, abs=1e-15)
        assert drift[k] < 1e-9 * abs(res.E[0])


def test_without_armature_the_energy_is_the_bodies_alone_bit_for_bit() -> None:
    """A motor with no armature adds nothing to T: the same bits as a run without motors."""
    a = g.simulate(FREE, Q0, QD0, (0.0, 0.2), t_eval=[0.0, 0.1, 0.2])
    b = g.simulate(FREE, Q0, QD0, (0.0, 0.2), t_eval=[0.0, 0.1, 0.2],
                   motors=control.Motor(armature=0.0))  # fmt: skip
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.E, b.E)
