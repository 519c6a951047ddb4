"""Smaller API items of issue 22: profiles.step's arguments (only t0 and the value after the step
are positional: smooth_step orders its values the other way, so a third positional value is
refused), what a step may drive, the control record's units (every angle in radians), and what
inverse_dynamics returns for a force-driven base (the slide's whole push, F(t) included)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, profiles

BAL = g.GimbalParams.balanced()


def test_step_takes_t0_and_the_value_after_it_and_v0_by_keyword():
    t = np.array([0.0, 1.0])
    np.testing.assert_array_equal(profiles.step(0.5, 2.0)(t), [0.0, 2.0])
    np.testing.assert_array_equal(profiles.step(0.5, 2.0, v0=-1.0)(t), [-1.0, 2.0])
    np.testing.assert_array_equal(profiles.step(0.5, v0=3.0)(t), [3.0, 1.0])
    # smooth_step(t0, t1, v0, v1)'s order would swap the values silently: refused, typed.
    with pytest.raises(g.InvalidParameterError, match=r"v0=\.\.\..*smooth_step"):
        profiles.step(0.5, 0.0, 1.0)
    with pytest.raises(TypeError):
        profiles.Step(0.5, 0.0, 1.0)  # type: ignore[misc]  # v0 is keyword-only there too


def test_a_step_is_a_set_point_change_for_a_controller_and_refused_for_base_motion():
    # Documented as such: any profile that may jump (forces, torques, references, directions).
    doc = profiles.step.__doc__ or ""
    assert "reference" in doc and "base motion" in doc
    pid = control.JointPID(kp=2.0, kd=0.2, feedforward="gravity",
                           reference=[0.0, profiles.step(0.2, 1.2, v0=1.0), 0.0])  # fmt: skip
    r = g.simulate(BAL, [0.0, 1.0, 0.0], [0, 0, 0], (0.0, 1.5), motors=control.Motor(),
                   controller=pid, t_eval=np.linspace(0.0, 1.5, 301))  # fmt: skip
    assert r.success
    assert abs(r.q[r.t < 0.2, 1] - 1.0).max() < 1e-6 and abs(r.q[-1, 1] - 1.2) < 0.01
    # No derivative kick at the jump: the command moves from holding against gravity by the
    # proportional step (kp * 0.2), not by an impulse through kd.
    tau = r.control.tau_cmd[:, 1]
    assert np.abs(tau - tau[0]).max() < 2.0 * 0.2 + 0.05
    with pytest.raises(g.InvalidParameterError, match="twice differentiable"):
        g.PrescribedBase(pitch=profiles.step(0.1, 0.01))


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    rel = np.einsum("ji,njk->nik", a, b)
    return np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


def test_the_control_record_gives_every_angle_in_radians():
    hold = control.AttitudeController(kp=20.0, kd=0.5, target="hold", rate=None)
    hand = g.PrescribedBase(pitch=profiles.sine(0.05, 2.0))
    r = g.simulate(BAL, [0.0, math.pi / 2, 0.0], [0, 0, 0], (0.0, 0.5), base=hand,
                   motors=control.Motor(), controller=hold, t_eval=np.linspace(0.0, 0.5, 51),
                   rtol=1e-10, atol=1e-12)  # fmt: skip
    c = r.control
    # "hold" keeps the start orientation: the error is the camera's rotation from it, in rad.
    np.testing.assert_allclose(c.attitude_error, _angle(r.R_C[0], r.R_C), atol=1e-7)
    assert 1e-4 < c.attitude_error.max() < 0.05
    assert control.ControlResult.UNITS["attitude_error"] == "rad"
    assert control.ControlResult.UNITS["target_yaw"] == "rad"
    assert "rad" in (control.ControlResult.__doc__ or "").split("attitude_error :")[1][:80]


def test_inverse_dynamics_gives_the_slides_whole_push():
    q, qd, qdd = [0.1, 0.5, 0.2, 0.0], [0.3, -0.2, 0.1, 0.4], [0.5, 0.2, -0.3, 1.5]
    for force in (0.0, 2.0):
        base = g.ForceDrivenBase(force=profiles.constant(force))
        tau = g.inverse_dynamics(g.GimbalParams(), q, qd, qdd, base=base).tau
        m, f = g.mass_and_forcing(g.GimbalParams(), q, qd, base=base)
        # M q'' - f is what F(t) leaves to find; the result is the whole push, F(t) included.
        np.testing.assert_allclose(tau[3], (m @ qdd - f)[3] + force, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau[:3], (m @ qdd - f)[:3], rtol=1e-12, atol=1e-12)
    doc = g.inverse_dynamics.__doc__ or ""
    assert "F(t) included" in doc and "M(q, t) q'' - f(q, q', t)``" not in doc
