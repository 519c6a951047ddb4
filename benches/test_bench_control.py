"""Motors on: a 5 s stabilised hand-shake run with a 1 kHz follow-mode attitude controller in
the core, against the same loop written in Python over 1 ms ``simulate`` chunks (what a user
does without controllers in the core), and a continuous-time controller against the unpowered
run of the same hand.

Group ``control``. The problem is the shipped ``stabilised`` scenario's first variant (the
balanced preset at phi = 90 deg, the handheld scenario's hand shake, motors with a 1.2 N m
limit) at rtol = 1e-6, atol = 1e-9, output every 10 ms. Times are recorded, never asserted;
each benchmark records the camera's RMS attitude error from the follow target, so that the
loops are compared at what they achieve.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs.control import analysis
from gimbal_rs.studies import loader

RATE = 1000.0
T_END = 5.0
KP, KD, TAU = 20.0, 0.5, 0.5
OPTS = {"rtol": 1e-6, "atol": 1e-9}


def _problem() -> tuple[g.GimbalParams, g.PrescribedBase, np.ndarray, control.Motor]:
    v = loader.load("stabilised").variants[0]
    assert isinstance(v.base, g.PrescribedBase)
    motor = control.Motor(torque_limit=1.2)
    return v.params, v.base, np.asarray(v.q0), motor


PARAMS, BASE, Q0, MOTOR = _problem()
T_EVAL = np.linspace(0.0, T_END, 501)


def _err(r: g.SimulationResult) -> float:
    e = analysis.follow_error(r.t, r.R_H, r.R_C)
    return float(np.sqrt(np.mean(e**2)))


def _controller(rate: float | None) -> control.AttitudeController:
    return control.AttitudeController(kp=KP, kd=KD, target="follow", follow_tau=TAU, rate=rate)


@pytest.mark.benchmark(group="control")
def test_control_in_the_core_1khz(benchmark):
    def run():
        return g.simulate(PARAMS, Q0, [0, 0, 0], (0.0, T_END), base=BASE, t_eval=T_EVAL,
                          motors=MOTOR, controller=_controller(RATE), **OPTS)  # fmt: skip

    r = benchmark(run)
    assert r.success
    # samples: the control samples, each a restart whose first evaluation reuses M and f.
    benchmark.extra_info.update(label="gimbal_rs, 1 kHz in the core", nfev=r.nfev,
                                samples=round(T_END * RATE),
                                attitude_error_rms_deg=_err(r))  # fmt: skip


@pytest.mark.benchmark(group="control")
def test_control_in_the_core_1khz_still_base(benchmark):
    """The same run with the handle held still: what the hand's motion costs (its six channels'
    sine terms at every stage time) against the rest (kernel, motors, controller, solver)."""

    def run():
        return g.simulate(PARAMS, Q0, [0, 0, 0], (0.0, T_END), base=g.FixedBase(),
                          t_eval=T_EVAL, motors=MOTOR, controller=_controller(RATE),
                          **OPTS)  # fmt: skip

    r = benchmark(run)
    assert r.success
    benchmark.extra_info.update(label="gimbal_rs, 1 kHz in the core, still base", nfev=r.nfev,
                                attitude_error_rms_deg=_err(r))  # fmt: skip


def _python_loop() -> tuple[g.SimulationResult, np.ndarray]:
    """The same follow-mode law in Python, the state carried across 1 ms simulate() calls with
    the torques held in each (the slow loop users write today)."""
    dt = 1.0 / RATE
    n = round(T_END * RATE)
    q, qd = Q0.astype(float), np.zeros(3)
    r0 = g.simulate(PARAMS, q, qd, (0.0, 0.0), base=BASE, t_eval=[0.0])
    rc0, rh = r0.R_C[0], r0.R_H[0]
    yaw_h = yaw0 = math.atan2(rh[1, 0], rh[0, 0])
    follow = yaw0
    alpha = 1.0 - math.exp(-dt / TAU)
    errs = np.zeros(n)
    last = r0
    for k in range(n):
        t0 = k * dt
        rc, rh, w = last.R_C[-1], last.R_H[-1], last.w_C[-1]
        raw = math.atan2(rh[1, 0], rh[0, 0])
        yaw_h += (raw - yaw_h + math.pi) % (2 * math.pi) - math.pi
        follow += alpha * (yaw_h - follow)
        a = follow - yaw0
        rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        rt = rz @ rc0
        e = 0.5 * sum(np.cross(rc[:, i], rt[:, i]) for i in range(3))
        torque = KP * e + KD * (np.array([0, 0, (yaw_h - follow) / TAU]) - w)
        # the motor axes z_H, x_A, z_B from the handle's orientation and the joint angles
        s0, c0, s1, c1 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
        xa = rh @ np.array([c0, s0, 0.0])
        ya = rh @ np.array([-s0, c0, 0.0])
        axes = [rh[:, 2], xa, rh[:, 2] * c1 - ya * s1]
        tau = [min(max(float(ax @ torque), -1.2), 1.2) for ax in axes]
        last = g.simulate(PARAMS, q, qd, (t0, t0 + dt), base=BASE, t_eval=[t0 + dt],
                          torques=tau, **OPTS)  # fmt: skip
        q, qd = last.q[-1], last.qd[-1]
        errs[k] = np.degrees(np.arccos(np.clip((np.trace(rt.T @ rc) - 1) / 2, -1, 1)))
    return last, errs


@pytest.mark.benchmark(group="control")
def test_control_python_loop_over_1ms_chunks(benchmark):
    last, errs = benchmark.pedantic(_python_loop, rounds=1, iterations=1)
    assert last.success
    rms = float(np.sqrt(np.mean(errs**2)))
    benchmark.extra_info.update(
        label="Python loop over 1 ms simulate() chunks", attitude_error_rms_deg=rms
    )


@pytest.mark.benchmark(group="control")
def test_control_continuous(benchmark):
    def run():
        return g.simulate(PARAMS, Q0, [0, 0, 0], (0.0, T_END), base=BASE, t_eval=T_EVAL,
                          motors=MOTOR, controller=_controller(None), **OPTS)  # fmt: skip

    r = benchmark(run)
    assert r.success
    benchmark.extra_info.update(label="gimbal_rs, continuous follow controller", nfev=r.nfev,
                                attitude_error_rms_deg=_err(r))  # fmt: skip


@pytest.mark.benchmark(group="control")
def test_control_unpowered_same_hand(benchmark):
    def run():
        return g.simulate(PARAMS, Q0, [0, 0, 0], (0.0, T_END), base=BASE, t_eval=T_EVAL, **OPTS)

    r = benchmark(run)
    assert r.success
    benchmark.extra_info.update(label="gimbal_rs, motors off (same hand)", nfev=r.nfev,
                                attitude_error_rms_deg=_err(r))  # fmt: skip
