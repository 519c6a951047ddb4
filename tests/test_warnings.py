"""Typed warnings where the result is valid but almost certainly not what was meant: a negative
gain, a control rate too low for the gains (the sampled loop's stability limit), a motor
saturated for the whole run, motors-on Monte Carlo samples that start at gimbal lock. Each is a
GimbalWarning (a UserWarning), says why and what to do, and is in the result's summary."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs import montecarlo as mc
from gimbal_rs.errors import (
    ControlRateWarning,
    DestabilisingGainWarning,
    GimbalLockWarning,
    GimbalWarning,
    SaturationWarning,
)
from gimbal_rs.montecarlo.metrics import sample_warnings

BAL = g.GimbalParams.balanced(damping=[0.0, 0.0, 0.0])
MOTOR = control.Motor(torque_limit=1.2, armature=2e-6, viscous=1e-3, coulomb=5e-3)
UP = [0.0, math.pi / 2, 0.0]  # phi = 90 deg: far from lock


def test_the_warnings_are_typed_and_exported():
    for w in (DestabilisingGainWarning, ControlRateWarning, SaturationWarning, GimbalLockWarning):
        assert issubclass(w, GimbalWarning) and issubclass(w, UserWarning)
    assert g.GimbalWarning is GimbalWarning


@pytest.mark.parametrize("make", [
    lambda: control.JointPID(kp=-1.0, kd=0.1),
    lambda: control.JointPID(kp=1.0, kd=[0.1, -0.1, 0.1]),
    lambda: control.JointPID(kp=1.0, ki=-0.5, kd=0.1),
    lambda: control.AttitudeController(kp=20.0, kd=-0.5),
    lambda: control.AttitudeController(kp=-20.0, kd=0.5, target="follow"),
])  # fmt: skip
def test_a_negative_gain_is_accepted_with_a_warning(make):
    with pytest.warns(DestabilisingGainWarning, match="negative.*positive feedback") as rec:
        c = make()
    assert isinstance(c, control.Controller)
    assert rec[0].filename == __file__  # it points at the user's line


def test_stabilising_gains_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        control.JointPID(kp=[0.0, 2.0, 0.0], kd=0.1)
        control.AttitudeController(kp=20.0, ki=1.0, kd=0.5, target="follow")


def _hold(rate, delay=False, kp=20.0, kd=0.5):
    return control.AttitudeController(kp=kp, kd=kd, target="hold", rate=rate, delay=delay)


def _run(ctrl, t_end=0.5):
    hand = g.PrescribedBase(pitch=g.profiles.sine(0.0035, 2.0))
    return g.simulate(BAL, UP, [0.0, 0.0, 0.0], (0.0, t_end), base=hand, motors=MOTOR,
                      controller=ctrl, t_eval=np.linspace(0.0, t_end, 251))  # fmt: skip


def _stable_from(w: warnings.WarningMessage) -> float:
    text = str(w.message)
    return float(text.split("stable from about ")[1].split(" Hz")[0])


def test_a_control_rate_too_low_for_the_gains_warns_and_the_loop_cannot_hold():
    # The case: the hold loop (kp 20, kd 0.5) at 50 Hz; at 1 kHz it holds.
    with pytest.warns(ControlRateWarning, match="50 Hz is too low") as rec:
        slow = _run(_hold(50.0))
    assert slow.success and slow.warnings and "too low" in repr(slow)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fast = _run(_hold(1000.0))
    assert fast.warnings == ()
    err = lambda r: float(np.sqrt(np.mean(r.control.attitude_error ** 2)))  # noqa: E731
    assert err(slow) > 5 * err(fast)  # the warned loop really does not hold
    # The threshold is the sampled loop's stability limit, not a tuning number: just below the
    # rate it names the run still warns, just above it does not, and the loop there holds.
    limit = _stable_from(rec[0])
    assert 50.0 < limit < 1000.0
    with pytest.warns(ControlRateWarning):
        _run(_hold(0.97 * limit), t_end=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        edge = _run(_hold(1.03 * limit))
    assert err(edge) < 5 * err(fast)


def test_the_rate_limit_follows_the_loop_physics():
    # A one-sample delay needs a faster loop; softer gains tolerate a slower one.
    def limit(**kw):
        with pytest.warns(ControlRateWarning) as rec:
            _run(_hold(20.0, **kw), t_end=0.02)
        return _stable_from(rec[0])

    base, delayed, soft = limit(), limit(delay=True), limit(kp=5.0, kd=0.125)
    assert delayed > base > soft
    # A joint PID on one joint: judged on that joint's inertia, the others free.
    with pytest.warns(ControlRateWarning, match="phi sqrt"):
        g.simulate(BAL, UP, [0, 0, 0], (0.0, 0.02), motors=MOTOR,
                   controller=control.JointPID(kp=[0, 20.0, 0], kd=[0, 0.5, 0], rate=30.0,
                                               reference=UP))  # fmt: skip


def test_a_continuous_law_or_an_unstable_law_is_not_judged_by_its_rate():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _run(_hold(None), t_end=0.05)
        # kd = 0 is undamped whatever the rate: the law's own design, not the rate's doing.
        _run(_hold(20.0, kd=0.0), t_end=0.05)


def test_a_motor_saturated_for_the_whole_run_warns():
    weak = control.Motor(torque_limit=1e-4)
    pid = control.JointPID(kp=5.0, kd=0.2, reference=[0.0, 1.0, 0.0])
    with pytest.warns(SaturationWarning, match="phi motor was saturated for the whole run"):
        r = g.simulate(BAL, UP, [0, 0, 0], (0.0, 0.2), motors=weak, controller=pid)
    assert r.control.saturated[:, 1].all()
    assert any("saturated for the whole run" in w for w in r.warnings)
    assert "saturated for the whole run" in repr(r)
    # Saturated part of the time only: a valid, intended run, no warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = g.simulate(BAL, UP, [0, 0, 0], (0.0, 0.5), motors=control.Motor(torque_limit=0.3),
                       controller=control.JointPID(kp=5.0, kd=0.2, reference=[0.0, 1.0, 0.0]))
    assert r.control.saturated.any() and not r.control.saturated.all(axis=0).any()


def test_the_study_summary_lists_a_runs_warnings():
    from gimbal_rs import summary

    class Sr:  # the part of a ScenarioRun the section reads
        pass

    with pytest.warns(ControlRateWarning):
        res = _run(_hold(50.0), t_end=0.05)
    run = type("Run", (), {"result": res, "variant": type("V", (), {"label": "slow",
               "description": "", "base": g.FixedBase(), "controller": _hold(1000.0)})(),
               "wall_time": 0.0, "error": None})()  # fmt: skip
    sc = type("Sc", (), {"name": "s", "title": "t", "description": "", "source": "x",
              "output": type("O", (), {"oscillation": False})()})()  # fmt: skip
    sr = Sr()
    sr.scenario, sr.runs = sc, [run]  # type: ignore[attr-defined]
    sr.completed = lambda: [run]  # type: ignore[attr-defined]
    text = "\n".join(summary._scenario_section(sr))
    assert "**slow: warning.** controller rate 50 Hz is too low" in text


def test_motors_on_monte_carlo_samples_starting_at_gimbal_lock_warn():
    on = {"motors": MOTOR, "controller": _hold(1000.0), "t_end": 0.05, "seed": 2}
    # The balanced preset's static equilibrium, the default start, is phi = 0: the lock.
    with pytest.warns(GimbalLockWarning, match="3 of 3 motors-on samples start at gimbal lock"):
        r = g.monte_carlo(g.GimbalParams.balanced(), 3, **on)
    assert np.all(np.abs(np.sin(r["q0_phi"])) < 1e-8)
    assert any("gimbal lock" in w for w in r.meta["warnings"])
    assert sample_warnings(r.table, motors=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Started where the stabiliser holds the camera, or with the motors off: no warning.
        up = g.monte_carlo(g.GimbalParams.balanced(), 3, initial=mc.Initial(mode="given", q=UP),
                           **on)  # fmt: skip
        off = g.monte_carlo(g.GimbalParams.balanced(), 3, t_end=0.05, seed=2)
    assert "warnings" not in up.meta and "warnings" not in off.meta


def test_monte_carlo_samples_saturated_for_the_whole_run_warn():
    weak = control.Motor(torque_limit=1e-4)
    pid = control.JointPID(kp=5.0, kd=0.2, reference=[0.0, 0.5, 0.0])
    with pytest.warns(SaturationWarning, match="2 of 2 samples had the phi motor saturated"):
        r = mc.run_batch(BAL, [UP, UP], t_end=0.05, motors=weak, controller=pid)
    assert np.all(r["saturated_time_phi"] >= r["t_final"] * (1 - 1e-9))


def test_monte_carlo_warns_of_drawn_negative_gains_and_a_rate_too_low():
    kw = {"motors": MOTOR, "t_end": 0.02, "seed": 4, "initial": mc.Initial(mode="given", q=UP)}
    with pytest.warns(DestabilisingGainWarning, match="drew a negative controller.kd"):
        r = g.monte_carlo(BAL, 6, controller=_hold(1000.0),
                          vary={"controller.kd": mc.uniform(-0.5, 0.5)}, **kw)  # fmt: skip
    assert any("negative controller.kd" in w for w in r.meta["warnings"])
    with pytest.warns(ControlRateWarning, match="50 Hz is too low"):
        g.monte_carlo(BAL, 2, controller=_hold(50.0), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g.monte_carlo(BAL, 2, controller=_hold(1000.0),
                      vary={"controller.kd": mc.uniform(0.4, 0.6)}, **kw)  # fmt: skip
    with pytest.warns(ControlRateWarning, match="50 Hz is too low"):
        mc.run_batch(BAL, [UP], t_end=0.02, motors=MOTOR, controller=_hold(50.0))


def test_a_gain_that_overflows_the_rate_check_is_a_warning_not_a_linalg_error() -> None:
    # kp at the largest double overflowed the sampled loop's matrix: numpy's LinAlgError
    # ("must not contain infs") escaped from simulate. Such a loop is unstable at every rate.
    ctl = control.AttitudeController(kp=1.7976931348623157e308, kd=0.25, target="follow",
                                     rate=333.3)
    with pytest.warns(ControlRateWarning, match="every rate up to"):
        r = g.simulate(g.GimbalParams(), [0.0, 1.2, 0.0], [0.0, 0.0, 0.0], (0.0, 0.005),
                       motors=control.Motor(torque_limit=1.0), controller=ctl, max_steps=3000)
    assert r.status in (0, -1)
