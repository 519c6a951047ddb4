"""Issue 25: Monte Carlo's per-sample ``attitude_error_rms``, ``attitude_error_p95`` and
``attitude_error_max`` columns, the statistics of simulate's ``attitude_error`` output (the
camera's rotation from its controller's own target) over the sample's points: checked against
simulate's output at the same points through the public API, for every kind of target, in the
lanes and in simulate's own driver, at output times and at steps."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, events, scenario
from gimbal_rs import montecarlo as mc

P = g.GimbalParams.balanced()
DEG = math.pi / 180.0
HAND = g.PrescribedBase(
    yaw=g.profiles.sine(6.0 * DEG, 1.5), pitch=g.profiles.sine(2.0 * DEG, 9.0),
    roll=g.profiles.sine(1.5 * DEG, 13.0), px=g.profiles.sine(0.004, 5.0),
)  # fmt: skip
MOTOR = control.Motor(torque_limit=0.3, armature=2e-6, viscous=1e-3)
Q0 = np.array([[0.0, 0.5 * math.pi + 0.02 * i, 0.01 * i] for i in range(3)])
T_END = 0.4
TE = np.linspace(0.0, T_END, 81)
NAMES = ("attitude_error_rms", "attitude_error_p95", "attitude_error_max")

CONTROLLERS = {
    "hold": control.AttitudeController(kp=20.0, kd=0.5, target="hold", rate=1000.0),
    "follow": control.AttitudeController(kp=20.0, kd=0.5, target="follow", follow_tau=0.2,
                                         rate=1000.0),  # fmt: skip
    "point": control.AttitudeController(kp=20.0, kd=0.5, target="point",
                                        direction=(1.0, 0.2, -0.1), rate=1000.0),  # fmt: skip
    "joint": control.JointPID(kp=2.0, kd=0.05, reference=(0.0, 0.5 * math.pi, 0.0),
                              rate=1000.0),  # fmt: skip
    "continuous follow, integral": control.AttitudeController(
        kp=20.0, ki=2.0, kd=0.5, target="follow", follow_tau=0.2, rate=None),
    "none": None,
}


def _expected(t: np.ndarray, e: np.ndarray) -> tuple[float, float, float]:
    """The three statistics of a series, written independently of the core: the trapezoid
    RMS over time, the time-weighted 95th percentile (each point weighted by half of each
    interval it bounds: the smallest value whose cumulative weight reaches 95%) and the max."""
    dt = np.diff(t)
    rms = math.sqrt(float(np.sum((e[1:] ** 2 + e[:-1] ** 2) * dt / 2)) / (t[-1] - t[0]))
    w = np.zeros_like(e)
    w[1:] += dt / 2
    w[:-1] += dt / 2
    order = np.argsort(e, kind="stable")
    cum = np.cumsum(w[order])
    p95 = float(e[order][np.searchsorted(cum, 0.95 * cum[-1])])
    return rms, p95, float(np.max(e))


def _runs(controller, t_eval):
    motors = None if controller is None else MOTOR
    return [g.simulate(P, q, np.zeros(3), (0.0, T_END), base=HAND, motors=motors,
                       controller=controller, t_eval=t_eval) for q in Q0]  # fmt: skip


def _error(run) -> np.ndarray:
    if run.control is not None:
        return np.asarray(run.control.attitude_error)
    # no controller: the rotation from the start orientation
    r = np.asarray(run["R_C"])
    rel = np.einsum("nji,jk->nik", r, r[0])
    return np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0))


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_the_columns_at_output_times_are_simulates_attitude_error(name: str) -> None:
    c = CONTROLLERS[name]
    motors = None if c is None else MOTOR
    b = mc.run_batch(P, Q0, base=HAND, motors=motors, controller=c, t_end=T_END, t_eval=TE,
                     stats_at="t_eval")  # fmt: skip
    assert (b["status"] == 0).all(), b["message"]
    for i, run in enumerate(_runs(c, TE)):
        want = _expected(run.t, _error(run))
        got = tuple(float(b[n][i]) for n in NAMES)
        # simulate reports the error in degrees from the core and turns it into radians
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14, err_msg=f"{name} {i}")
        assert 0.0 <= got[0] <= got[2] and got[1] <= got[2]


@pytest.mark.parametrize("name", ["hold", "point", "joint", "none", "continuous follow, integral"])
def test_the_columns_at_steps_are_simulates_attitude_error_at_its_steps(name: str) -> None:
    # At steps: simulate's every-step outputs (t_eval=None) are the sample's points.
    c = CONTROLLERS[name]
    motors = None if c is None else MOTOR
    b = mc.run_batch(P, Q0, base=HAND, motors=motors, controller=c, t_end=T_END)
    assert (b["status"] == 0).all(), b["message"]
    for i, run in enumerate(_runs(c, None)):
        want = _expected(run.t, _error(run))
        got = tuple(float(b[n][i]) for n in NAMES)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14, err_msg=f"{name} {i}")


def test_a_sampled_follow_target_at_steps_differs_only_by_the_samples_own_update() -> None:
    # At a control sample's instant the lanes take the point where they restart, with the
    # new sample's follow heading; simulate's output there reads the sample before (the
    # command in effect just before t). The follow heading moves by (1 - exp(-dt/tau)) of its
    # gap per sample, so the statistics agree to far better than the error itself.
    c = CONTROLLERS["follow"]
    b = mc.run_batch(P, Q0, base=HAND, motors=MOTOR, controller=c, t_end=T_END)
    for i, run in enumerate(_runs(c, None)):
        want = _expected(run.t, _error(run))
        got = tuple(float(b[n][i]) for n in NAMES)
        np.testing.assert_allclose(got, want, rtol=2e-2)
        assert got[0] > 1e-4  # the hand's 6 deg of yaw reaches the camera through the follow lag


def test_the_columns_ride_with_events_in_simulates_driver() -> None:
    # An event sends the samples through simulate's driver; the columns are its outputs'.
    c = CONTROLLERS["follow"]
    ev = [events.lock_index(1e-6)]
    b = mc.run_batch(P, Q0, base=HAND, motors=MOTOR, controller=c, t_end=T_END, t_eval=TE,
                     stats_at="t_eval", events=ev)  # fmt: skip
    for i, run in enumerate(_runs(c, TE)):
        want = _expected(run.t, _error(run))
        np.testing.assert_allclose([b[n][i] for n in NAMES], want, rtol=1e-9, atol=1e-14)


def test_no_controller_error_is_the_camera_rotation_from_the_start() -> None:
    b = mc.run_batch(P, Q0, base=HAND, t_end=T_END)
    np.testing.assert_allclose(b["attitude_error_max"], b["camera_rotation_max"], rtol=1e-12)


def test_gains_move_the_attitude_error_where_the_jitter_barely_moves() -> None:
    # The issue: camera_jitter_rms is dominated by the follow motion and hardly moves with the
    # gains; the error from the controller's own target does (the shipped tune design).
    v = scenario.load("tune").variants[0]
    out = {}
    for k in (0.5, 3.0):
        c = replace(v.controller, kp=20.0 * k, kd=0.5 * k)
        r = mc.monte_carlo(v.params, n=8, seed=3, t_end=1.0, motors=v.motors, controller=c,
                           initial=mc.Initial(mode="given", q=[0, math.pi / 2, 0]))  # fmt: skip
        assert r.ok.all()
        out[k] = [np.percentile(r[n], 95) for n in ("attitude_error_rms", "camera_jitter_rms")]
    assert out[3.0][0] < 0.3 * out[0.5][0]
    assert abs(out[3.0][1] - out[0.5][1]) < 0.1 * out[0.5][1]


def test_the_columns_are_in_the_metrics_and_the_summary() -> None:
    for n in NAMES:
        assert n in mc.METRICS and mc.METRICS[n].unit == "rad"
        assert n in g._core.MC_STAT_NAMES
