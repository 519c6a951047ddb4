"""Issue 25's firmware signal chain: per-axis attitude gains, the gyro low-pass and notches, the
D-term low-pass, the anti-windup, the slew limit, the follow shaping and the gyro's vibration
tones. Each filter's response against its closed form and against a sine through ``simulate``;
the lanes against simulate bit for bit with each option (the Rust test ``lanes_isa.rs`` checks
them on every instruction set); the loop analysis with the filters; typed errors."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import warnings

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import _core, control
from gimbal_rs import montecarlo as mc
from gimbal_rs.control import AttitudeController, LowPass, Motor, Notch, SensorNoise
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.studies import loader

RATE = 1000.0
T = 1.0 / RATE
P = g.GimbalParams.balanced()
DEG = math.pi / 180.0


# -- closed forms ------------------------------------------------------------------------------
def _x(f: np.ndarray, f0: float) -> np.ndarray:
    """The bilinear transform's prewarped frequency axis: tan(pi f T) / tan(pi f0 T)."""
    return np.tan(np.pi * f * T) / math.tan(math.pi * f0 * T)


def _closed(kind: str, f: np.ndarray, **k: float) -> np.ndarray:
    """The analog prototype at the prewarped frequency: the bilinear transform's response."""
    if kind == "lp1":
        return 1.0 / (1.0 + 1j * _x(f, k["cutoff"]))
    if kind == "lp2":
        x = _x(f, k["cutoff"])
        return 1.0 / (1.0 - x**2 + 1j * x / k["q"])
    x = _x(f, k["centre"])
    a, q = 10.0 ** (k["depth"] / 40.0), k["centre"] / k["width"]
    return (1.0 - x**2 + 1j * x * a / q) / (1.0 - x**2 + 1j * x / (a * q))


def _biquad_response(c: list[float], f: np.ndarray) -> np.ndarray:
    z1 = np.exp(-2j * np.pi * f * T)
    return (c[0] + c[1] * z1 + c[2] * z1**2) / (1.0 + c[3] * z1 + c[4] * z1**2)


def _stages(ctrl: AttitudeController) -> list[list[float]]:
    return _core.chain_coefficients(ctrl.chain_spec(), ctrl.rate)


def _run_biquads(stages: list[list[float]], x: np.ndarray) -> np.ndarray:
    """The difference equations of docs/MODEL.md, from rest."""
    y = np.array(x, dtype=float)
    for b0, b1, b2, a1, a2 in stages:
        out = np.zeros_like(y)
        x1 = x2 = y1 = y2 = 0.0
        for n, xn in enumerate(y):
            yn = b0 * xn + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            out[n] = yn
            x1, x2, y1, y2 = xn, x1, yn, y1
        y = out
    return y


FILTERS = [
    ("lp1", {"gyro_lowpass": LowPass(80.0)}, {"cutoff": 80.0}),
    ("lp2", {"gyro_lowpass": LowPass(150.0, order=2, q=0.9)}, {"cutoff": 150.0, "q": 0.9}),
    ("notch", {"notches": [Notch(120.0, 30.0, -30.0)]},
     {"centre": 120.0, "width": 30.0, "depth": -30.0}),
    ("lp1", {"dterm_lowpass": LowPass(60.0)}, {"cutoff": 60.0}),
    ("lp2", {"dterm_lowpass": LowPass(200.0, order=2, q=0.5)}, {"cutoff": 200.0, "q": 0.5}),
]  # fmt: skip
F = np.array([0.5, 3.0, 20.0, 60.0, 80.0, 119.0, 120.0, 150.0, 300.0, 490.0])


@pytest.mark.parametrize(("kind", "kw", "closed"), FILTERS)
def test_each_filters_discrete_response_is_its_closed_form(kind, kw, closed):
    ctrl = AttitudeController(kp=10.0, kd=0.3, rate=RATE, **kw)
    stages = _stages(ctrl)
    active = [k for k, c in enumerate(stages) if c != [1.0, 0.0, 0.0, 0.0, 0.0]]
    assert len(active) == 1
    assert active[0] == (4 if "dterm_lowpass" in kw else 1 if kind == "notch" else 0)
    h = _biquad_response(stages[active[0]], F)
    want = _closed(kind, F, **closed)
    np.testing.assert_allclose(h, want, rtol=1e-9, atol=1e-12)
    if kind == "notch":  # the depth at the centre, unity far from it
        assert 20 * math.log10(abs(_biquad_response(stages[1], np.array([120.0]))[0])) \
            == pytest.approx(-30.0, abs=1e-9)  # fmt: skip
        assert abs(h[0]) == pytest.approx(1.0, abs=1e-4)
    else:  # at the cutoff: -3 dB for the first order, Q for the second (prewarped there)
        fc = closed["cutoff"]
        hc = abs(_biquad_response(stages[active[0]], np.array([fc]))[0])
        assert hc == pytest.approx(closed["q"] if kind == "lp2" else 1.0 / math.sqrt(2.0),
                                   rel=1e-9)  # fmt: skip


def _tone_run(ctrl: AttitudeController, t_end: float) -> np.ndarray:
    """The commands of a still camera (balanced, at rest where gravity holds it: phi = 0, and
    motors that deliver nothing, 1e-15 N m) whose gyro reads only the controller's tone, one per
    sample (the outputs half a sample after each)."""
    te = (np.arange(int(t_end * RATE) - 1) + 0.5) * T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", g.errors.SaturationWarning)
        r = g.simulate(P, [0.0, 0.0, 0.0], np.zeros(3), (0.0, t_end), t_eval=te,
                       motors=Motor(torque_limit=1e-15), controller=ctrl)  # fmt: skip
    assert r.control is not None
    return r.control.tau_cmd  # type: ignore[no-any-return]


_CHAIN = {"gyro_lowpass": LowPass(150.0, order=2, q=0.8),
          "notches": [Notch(120.0, 25.0, -24.0), Notch(300.0, 60.0, -12.0)],
          "dterm_lowpass": LowPass(90.0)}  # fmt: skip
TONES = [(f, kw) for f in (35.0, 120.0) for kw in [_CHAIN, *(k for _, k, _ in FILTERS)]]


@pytest.mark.parametrize(("f", "chain"), TONES)
def test_a_tone_through_simulate_comes_out_filtered_as_the_transfer_function_says(f, chain):
    # kp = ki = 0: the command is kd J^T (camera axes) times the D-term of the gyro, the tone:
    # per joint a constant times the filters' output. Against a run without filters, the
    # chain's difference equations sample by sample, and the steady sine's amplitude and phase
    # against H(e^{jwT}); each filter alone, and all of them in series.
    amp = 0.02
    noise = SensorNoise(tones=[(f, amp)])
    plain = AttitudeController(kd=0.05, rate=RATE, noise=noise)
    filt = AttitudeController(kd=0.05, rate=RATE, noise=noise, **chain)
    t_end = 0.6
    u0, u1 = _tone_run(plain, t_end), _tone_run(filt, t_end)
    k = np.arange(len(u0))
    x = amp * np.sin(2 * np.pi * f * k * T)
    # The unfiltered command is -kd s_i x (s_i the joint's share of the camera axes).
    s = (u0 * x[:, None]).sum(0) / (x @ x)
    assert np.max(np.abs(u0 - np.outer(x, s))) < 1e-9 * np.max(np.abs(u0))
    j = int(np.argmax(np.abs(s)))
    y = u1[:, j] / s[j]
    stages = _stages(filt)
    np.testing.assert_allclose(y, _run_biquads(stages, x), rtol=0, atol=1e-9 * amp)
    # The steady sine (the last half): amplitude and phase against the response.
    h = np.prod([_biquad_response(c, np.array([f]))[0] for c in stages])
    half = k >= len(k) // 2
    w = 2 * np.pi * f * k[half] * T
    basis = np.column_stack([np.sin(w), np.cos(w)])
    (a, b), *_ = np.linalg.lstsq(basis, y[half], rcond=None)
    got = complex(a, b) / amp  # y = Re(H) sin + Im(H) cos for x = sin
    assert abs(got) == pytest.approx(abs(h), rel=2e-3)
    assert math.remainder(np.angle(got) - np.angle(h), 2 * math.pi) == pytest.approx(0.0,
                                                                                     abs=2e-3)


# -- the lanes against simulate, option by option ----------------------------------------------
HAND = g.PrescribedBase(
    yaw=g.profiles.sine(3.0 * DEG, 7.0), pitch=g.profiles.sine(2.0 * DEG, 9.0),
    roll=g.profiles.sine(1.0 * DEG, 13.0), px=g.profiles.sine(0.004, 5.0),
)  # fmt: skip
MOTOR = control.Motor(torque_limit=0.3, armature=2e-6, viscous=1e-3)
Q0 = np.array([[0.0, 0.5 * math.pi + 0.01 * i, 0.0] for i in range(3)])
TE = np.linspace(0.0, 0.3, 61)

OPTIONS = {
    "per_axis_gains": {"kp": (20.0, 16.0, 25.0), "ki": (1.0, 2.0, 0.5)},
    "per_axis_gains_continuous": {"kp": (20.0, 16.0, 25.0), "kd": (0.5, 0.4, 0.6), "rate": None},
    "gyro_lowpass_1": {"gyro_lowpass": LowPass(90.0)},
    "gyro_lowpass_2": {"gyro_lowpass": LowPass(120.0, order=2, q=0.6)},
    "notches": {"notches": [Notch(40.0, 10.0), Notch(75.0, 20.0, -40.0), Notch(150.0, 30.0)]},
    "dterm_lowpass": {"dterm_lowpass": LowPass(70.0, order=2)},
    "anti_windup": {"ki": 30.0, "anti_windup": True},
    "slew_limit": {"slew_limit": 20.0},
    "follow_shaping": {"follow_deadband": 0.5 * DEG, "follow_expo": 0.4,
                       "follow_speed": 5.0 * DEG},
    "tones": {"noise": SensorNoise(tones=[(45.0, 0.01), (90.0, 0.003)])},
}  # fmt: skip


@pytest.mark.parametrize("option", list(OPTIONS))
def test_the_lanes_run_each_option_as_simulate_does_bit_for_bit(option):
    kw = {"kp": 20.0, "kd": 0.5, "target": "follow", "rate": RATE, **OPTIONS[option]}
    ctrl = AttitudeController(**kw)
    b = mc.run_batch(P, Q0, base=HAND, motors=MOTOR, controller=ctrl, t_end=0.3, t_eval=TE,
                     trajectories=True)  # fmt: skip
    runs = [g.simulate(P, q, np.zeros(3), (0.0, 0.3), base=HAND, motors=MOTOR, t_eval=TE,
                       controller=ctrl) for q in Q0]  # fmt: skip
    plain = g.simulate(P, Q0[0], np.zeros(3), (0.0, 0.3), base=HAND, motors=MOTOR, t_eval=TE,
                       controller=AttitudeController(kp=20.0, kd=0.5, target="follow",
                                                     rate=RATE))  # fmt: skip
    assert b.trajectories is not None
    for i, r in enumerate(runs):
        assert b["status"][i] == r.status == 0
        assert (b["nfev"][i], b["n_accepted"][i]) == (r.nfev, r.n_accepted)
        got = b.trajectories[i][:, :6]
        assert np.array_equal(got, np.hstack([r.q, r.qd])), (option, i)
    assert not np.array_equal(runs[0].q, plain.q), "the option changes nothing"


def test_a_scalar_gain_and_three_equal_ones_name_the_same_controller_spec():
    a = AttitudeController(kp=20.0, kd=0.5)
    b = AttitudeController(kp=[20.0, 20.0, 20.0], kd=0.5)
    assert a.kp == 20.0 and b.kp == (20.0, 20.0, 20.0)
    assert a.law()[1:4] == b.law()[1:4]
    r1 = g.simulate(P, Q0[0], np.zeros(3), (0.0, 0.1), base=HAND, motors=MOTOR, controller=a)
    r2 = g.simulate(P, Q0[0], np.zeros(3), (0.0, 0.1), base=HAND, motors=MOTOR, controller=b)
    assert np.array_equal(r1.q, r2.q)


# -- anti-windup -------------------------------------------------------------------------------
def test_the_anti_windup_keeps_a_saturating_motor_from_throwing_the_camera_around():
    # Integral action on motors that can hold the camera but not much more: the camera droops
    # at the start, the handle pitches 40 deg in 0.1 s; the motors saturate, the integrators
    # wind up and throw the camera round to about 180 deg from its target. Held while a
    # command saturates, they do not: the camera recovers.
    hand = g.PrescribedBase(pitch=g.profiles.smooth_step(0.5, 0.6, 0.0, 40.0 * DEG))
    te = np.linspace(0.0, 3.0, 301)

    def error(anti_windup: bool) -> np.ndarray:
        c = AttitudeController(kp=3.0, ki=20.0, kd=0.08, rate=RATE, anti_windup=anti_windup)
        r = g.simulate(P, [0.0, 0.5 * math.pi, 0.0], np.zeros(3), (0.0, 3.0), base=hand,
                       motors=Motor(torque_limit=0.2), controller=c, t_eval=te)  # fmt: skip
        assert r.control is not None
        return np.degrees(r.control.attitude_error)  # type: ignore[no-any-return]

    wound, held = error(False), error(True)
    assert wound.max() > 170.0
    assert held.max() < 70.0 and held[-1] < 1.0, (held.max(), held[-1])


# -- slew limit and follow shaping -------------------------------------------------------------
def test_the_slew_limit_bounds_the_commands_step():
    c = AttitudeController(kp=20.0, kd=0.5, rate=RATE, target="follow", slew_limit=5.0)
    te = (np.arange(299) + 0.5) * T
    r = g.simulate(P, Q0[0], np.zeros(3), (0.0, 0.3), base=HAND, motors=MOTOR, controller=c,
                   t_eval=te)  # fmt: skip
    assert r.control is not None
    steps = np.abs(np.diff(r.control.tau_cmd, axis=0))
    assert steps.max() <= 5.0 * T * (1 + 1e-12)
    assert np.abs(r.control.tau_cmd[0]).max() <= 5.0 * T * (1 + 1e-12)
    assert steps.max() > 0.5 * 5.0 * T  # the limit is reached


def test_the_follow_deadband_holds_the_target_and_the_speed_limit_bounds_its_rate():
    hand = g.PrescribedBase(yaw=g.profiles.polynomial(0.0, 1.0))  # 1 rad/s turn
    te = np.linspace(0.0, 1.0, 101)

    def yaw(**kw: float) -> np.ndarray:
        c = AttitudeController(kp=5.0, kd=0.2, rate=RATE, target="follow", follow_tau=0.2, **kw)
        r = g.simulate(P, [0.0, 0.5 * math.pi, 0.0], np.zeros(3), (0.0, 1.0), base=hand,
                       motors=Motor(torque_limit=1.0), controller=c, t_eval=te)  # fmt: skip
        assert r.control is not None
        return r.control.target_yaw  # type: ignore[no-any-return]

    free, dead, slow = yaw(), yaw(follow_deadband=0.3), yaw(follow_speed=0.25)
    assert free[30] > 0.05
    assert np.all(dead[te <= 0.29] == dead[0])  # within the deadband the target stays
    assert np.all(np.diff(slow) <= 0.25 * (te[1] - te[0]) * (1 + 1e-9))
    # Once the lag's step exceeds it, the target moves at the speed limit.
    np.testing.assert_allclose(np.diff(slow[20:]), 0.25 * (te[1] - te[0]), rtol=1e-9)


# -- the loop analysis -------------------------------------------------------------------------
#: The loop analysis needs python-control (the ``control`` extra).
needs_control = pytest.mark.skipif(importlib.util.find_spec("control") is None,
                                   reason="python-control is not installed")  # fmt: skip
MA = Motor(torque_limit=1.0, armature=2e-5)
QA = [0.0, 1.2, 0.0]


def _analysis(**kw: object) -> control.LoopAnalysis:
    c = AttitudeController(kp=20.0, kd=0.5, rate=RATE, feedforward="gravity",
                           **kw)  # type: ignore[arg-type]  # fmt: skip
    return control.analyze(P, MA, c, QA)


@needs_control
def test_the_analysis_puts_the_filters_in_the_rate_path_as_their_transfer_functions_say():
    # The law is linear in its gains, so the loop with a filter on the gyro is
    # L = kp L_P + kd F(e^{jwT}) L_D exactly: L_P, L_D the loops of kp = 1 and kd = 1 alone.
    chain = {"gyro_lowpass": LowPass(60.0, order=2, q=0.7), "notches": [Notch(150.0, 40.0)],
             "dterm_lowpass": LowPass(120.0)}  # fmt: skip
    f = np.array([1.0, 8.0, 30.0, 60.0, 150.0, 400.0])
    filt = _analysis(**chain).frequency_response(f).L
    ff = {"rate": RATE, "feedforward": "gravity"}
    lp = control.analyze(P, MA, AttitudeController(kp=1.0, **ff), QA)  # type: ignore[arg-type]
    ld = control.analyze(P, MA, AttitudeController(kd=1.0, **ff), QA)  # type: ignore[arg-type]
    stages = _stages(AttitudeController(kp=20.0, kd=0.5, rate=RATE, **chain))  # type: ignore[arg-type]
    h = np.prod([_biquad_response(c, f) for c in stages], axis=0)
    want = 20.0 * lp.frequency_response(f).L + 0.5 * h[:, None, None] * ld.frequency_response(f).L
    np.testing.assert_allclose(filt, want, rtol=1e-8, atol=1e-10)


@needs_control
def test_a_low_pass_lowers_the_phase_margin_by_its_phase_lag_at_crossover():
    base = _analysis()
    lagged = [_analysis(gyro_lowpass=LowPass(fc)) for fc in (400.0, 150.0, 60.0)]
    pms = [a.phase_margin for a in lagged]
    assert base.phase_margin > pms[0] > pms[1] > pms[2]
    # The low-pass lags only the D part of the loop (L = kp L_P + kd F L_D): the margin drops,
    # by less than the filter's own lag at the crossover.
    fc = lagged[0].phase_margin_frequency
    lag = -math.degrees(np.angle(_closed("lp1", np.array([fc]), cutoff=400.0)[0]))
    assert 0.0 < base.phase_margin - pms[0] < lag


@needs_control
def test_a_notch_at_a_tone_removes_it_from_the_camera():
    tone = 85.0
    noise = SensorNoise(tones=[(tone, 0.2)])
    te = np.linspace(0.5, 1.0, 501)

    def jitter(**kw: object) -> float:
        c = AttitudeController(kp=20.0, kd=0.5, rate=RATE, noise=noise, feedforward="gravity",
                               **kw)  # type: ignore[arg-type]  # fmt: skip
        r = g.simulate(P, QA, np.zeros(3), (0.0, 1.0), t_eval=te, motors=MA, controller=c)
        assert r.control is not None
        return float(np.sqrt(np.mean(r.control.attitude_error**2)))

    raw, notched = jitter(), jitter(notches=[Notch(tone, 20.0, -40.0)])
    assert notched < 0.05 * raw, (raw, notched)
    # The analysis sees the notch too: the margins move.
    assert _analysis(notches=[Notch(tone, 20.0, -40.0)]).phase_margin != _analysis().phase_margin


@needs_control
def test_per_axis_gains_enter_the_analysis_about_the_camera_axes():
    # Lowering only the yaw gain (about z_C) lowers the loop gain about the camera's z axis.
    a = _analysis()
    axes = AttitudeController(kp=(20.0, 20.0, 5.0), kd=(0.5, 0.5, 0.1), rate=RATE,
                              feedforward="gravity")  # fmt: skip
    b = control.analyze(P, MA, axes, QA)
    f = np.array([2.0])
    rc = a._loop.plant.R_C
    la, lb = a.frequency_response(f).L[0], b.frequency_response(f).L[0]
    za, zb = rc[:, 2] @ la @ rc[:, 2], rc[:, 2] @ lb @ rc[:, 2]
    xa, xb = rc[:, 0] @ la @ rc[:, 0], rc[:, 0] @ lb @ rc[:, 0]
    assert abs(zb) < 0.5 * abs(za)
    assert xb == pytest.approx(xa, rel=1e-6)


# -- typed errors ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: AttitudeController(kp=1.0, gyro_lowpass=LowPass(600.0)), "Nyquist"),
        (lambda: AttitudeController(kp=1.0, rate=200.0, notches=[Notch(100.0, 5.0)]), "Nyquist"),
        (lambda: AttitudeController(kp=1.0, dterm_lowpass=LowPass(50.0), rate=None), "discrete"),
        (lambda: AttitudeController(kp=1.0, notches=[Notch(50.0, 5.0)] * 4), "at most 3"),
        (lambda: AttitudeController(kp=1.0, gyro_lowpass=80.0), "LowPass"),
        (lambda: AttitudeController(kp=1.0, follow_expo=1.5), "follow_expo"),
        (lambda: AttitudeController(kp=1.0, follow_deadband=-0.1), "follow_deadband"),
        (lambda: AttitudeController(kp=1.0, follow_speed=0.0), "follow_speed"),
        (lambda: AttitudeController(kp=1.0, slew_limit=0.0), "slew_limit"),
        (lambda: AttitudeController(kp=1.0, slew_limit=5.0, rate=None), "sampled"),
        (lambda: AttitudeController(kp=1.0, anti_windup="yes"), "anti_windup"),
        (lambda: AttitudeController(kp=1.0, anti_windup=True, rate=None), "sampled"),
        (lambda: AttitudeController(kp=[1.0, 2.0]), "pitch, roll, yaw"),
        (lambda: AttitudeController(kp=[1.0, 2.0, math.nan]), r"kp\[2\] \(yaw\)"),
        (lambda: LowPass(-5.0), "cutoff"),
        (lambda: LowPass(50.0, order=3), "order"),
        (lambda: LowPass(50.0, order=2, q=0.0), "q"),
        (lambda: Notch(50.0, -1.0), "width"),
        (lambda: Notch(50.0, 5.0, depth=3.0), "depth"),
        (lambda: Notch(math.inf, 5.0), "centre"),
        (lambda: SensorNoise(tones=[(0.0, 1.0)]), "frequency"),
        (lambda: SensorNoise(tones=[(50.0, math.inf)]), "tones"),
        (lambda: SensorNoise(tones=[(50.0,)]), "tones"),
        (lambda: SensorNoise(tones=5.0), "tones"),
        (lambda: AttitudeController(kp=1.0, rate=None, noise=SensorNoise(tones=[(9.0, 1.0)])),
         "sampled"),
    ],
)  # fmt: skip
def test_bad_signal_chain_inputs_raise_typed_errors_naming_the_parameter(make, match):
    with pytest.raises(InvalidParameterError, match=match):
        make()


# -- files and Monte Carlo ---------------------------------------------------------------------
SCENARIO = """
name = "chain"
title = "t"
angle_unit = "deg"
[params]
preset = "balanced"
[initial]
phi = 90.0
[time]
t_end = 0.1
n_out = 11
[motors]
torque_limit = 1.0
[controller]
kind = "attitude"
target = "follow"
kp = [20.0, 18.0, 12.0]
kd = 0.5
rate = 1000.0
anti_windup = true
slew_limit = 50.0
follow_deadband = 2.0
follow_expo = 0.3
follow_speed = 90.0
noise = { gyro = 0.001, tones = [[120.0, 0.02]] }
gyro_lowpass = { cutoff = 150.0, order = 2, q = 0.8 }
dterm_lowpass = { cutoff = 80.0 }
notches = [{ centre = 120.0, width = 30.0, depth = -30.0 }]
"""


def test_a_scenario_file_configures_the_signal_chain():
    sc = loader.loads(SCENARIO, source="chain.toml")
    c = sc.variants[0].simulate_kwargs()["controller"]
    assert isinstance(c, AttitudeController)
    assert c.kp == (20.0, 18.0, 12.0) and c.anti_windup and c.slew_limit == 50.0
    assert c.follow_deadband == pytest.approx(2.0 * DEG)
    assert c.follow_speed == pytest.approx(90.0 * DEG)
    assert c.gyro_lowpass == LowPass(150.0, order=2, q=0.8)
    assert c.dterm_lowpass == LowPass(80.0)
    assert c.notches == (Notch(120.0, 30.0, -30.0),)
    assert c.noise.tones == ((120.0, 0.02),)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("cutoff = 150.0", "cutoff = 800.0"), "Nyquist"),
        (("width = 30.0", "widht = 30.0"), "did you mean 'width'"),
        (("follow_expo = 0.3", "follow_expo = 2.0"), "follow_expo"),
        (("order = 2", "order = 4"), "gyro_lowpass.order"),
        (("tones = [[120.0, 0.02]]", "tones = [[120.0]]"), "tones"),
    ],
)
def test_bad_signal_chain_keys_name_the_key(edit, match):
    with pytest.raises(InvalidParameterError, match=match):
        loader.loads(SCENARIO.replace(*edit, 1), source="chain.toml")


def test_monte_carlo_varies_the_chains_numbers():
    names = control.CONTROL_VARY_NAMES
    for n in ("controller.kp.yaw", "controller.gyro_lowpass.cutoff", "controller.notches.2.depth",
              "controller.slew_limit", "controller.follow_expo"):  # fmt: skip
        assert n in names
    ctrl = AttitudeController(kp=20.0, kd=0.5, rate=RATE, target="follow",
                              gyro_lowpass=LowPass(100.0))  # fmt: skip
    vary = {"controller.gyro_lowpass.cutoff": mc.uniform(60.0, 200.0),
            "controller.kp.yaw": mc.uniform(10.0, 30.0)}  # fmt: skip
    start = mc.Initial(mode="given", q=(0.0, 0.5 * math.pi, 0.0))
    r = mc.monte_carlo(P, n=4, seed=3, t_end=0.2, motors=MOTOR, controller=ctrl, vary=vary,
                       initial=start)  # fmt: skip
    assert r.ok.all()
    assert len(set(r["param.controller.gyro_lowpass.cutoff"])) == 4
    # A notch the controller does not have cannot vary.
    with pytest.raises(InvalidParameterError, match="notch"):
        mc.monte_carlo(P, n=2, seed=3, t_end=0.1, motors=MOTOR, controller=ctrl, initial=start,
                       vary={"controller.notches.0.centre": mc.uniform(50.0, 60.0)})


@needs_control
def test_tune_takes_per_axis_gains_and_filter_settings_as_free_numbers():
    from gimbal_rs.control.tune import _gain, _with

    c = AttitudeController(kp=20.0, kd=0.5, target="follow", rate=RATE, feedforward="gravity",
                           gyro_lowpass=LowPass(150.0), notches=[Notch(90.0, 20.0)])  # fmt: skip
    d = _with(c, {"kp.yaw": 12.0, "gyro_lowpass.cutoff": 120.0, "notches.0.width": 30.0})
    assert d.kp == (20.0, 20.0, 12.0)  # type: ignore[attr-defined]
    assert d.gyro_lowpass == LowPass(120.0)  # type: ignore[attr-defined]
    assert d.notches == (Notch(90.0, 30.0),)  # type: ignore[attr-defined]
    assert _gain(d, "kp.yaw") == 12.0 and _gain(d, "kp") == 20.0
    assert _with(d, {"kp": 5.0}).kp == 5.0  # type: ignore[attr-defined]
    # A filter the controller has not got is no free number of it.
    with pytest.raises(InvalidParameterError, match="dterm_lowpass.cutoff"):
        control.tune(P, MOTOR, c, free={"dterm_lowpass.cutoff": (50.0, 100.0)}, n=2)
    pytest.importorskip("cma")
    free = {"kp.yaw": (10.0, 30.0), "gyro_lowpass.cutoff": (80.0, 300.0)}
    r = control.tune(P, MOTOR, c, free=free, n=4, t_end=0.3, iterations=1, seed=2)
    seen = {(x.gains["kp.yaw"], x.gains["gyro_lowpass.cutoff"]) for x in r.candidates}
    assert len(seen) == len(r.candidates) > 1
    t = r.controller
    assert isinstance(t, AttitudeController) and t.gyro_lowpass is not None
    assert (_gain(t, "kp.yaw"), t.gyro_lowpass.cutoff) == (r.gains["kp.yaw"],
                                                          r.gains["gyro_lowpass.cutoff"])


def test_the_transmissibility_summary_writes_gains_per_axis(tmp_path):
    # Its text formatted kp with ':g', which a controller with three gains broke.
    pytest.importorskip("matplotlib")
    from gimbal_rs.control import studies

    f = np.array([1.0, 2.0])
    one = np.ones((2, 3, 3), dtype=complex)
    ctl = AttitudeController(kp=(20.0, 18.0, 12.0), kd=0.5, rate=RATE)
    res = studies.TransmissibilityResult(f, one, 0.5 * one, 2.0, controller=ctl)
    studies.write_transmissibility(tmp_path, res)
    assert "kp = (20, 18, 12) N m/rad" in (tmp_path / "summary.md").read_text()


# -- the analysis against the simulation ---------------------------------------------------------
_FOLLOW = AttitudeController(kp=20.0, kd=0.5, target="follow", follow_tau=0.5, rate=RATE,
                             feedforward="gravity")  # fmt: skip
_POSE = np.radians([0.0, 90.0, 0.0])
_MOTOR = Motor(armature=2e-6, viscous=1e-3)


def _scaled(ctl: AttitudeController, s: float) -> AttitudeController:
    return dataclasses.replace(ctl, kp=tuple(s * x for x in ctl.gains("kp")),
                               ki=tuple(s * x for x in ctl.gains("ki")),
                               kd=tuple(s * x for x in ctl.gains("kd")))  # fmt: skip


def _growth(ctl: AttitudeController, t_end: float) -> float:
    """The joint rates' largest over the last sixth of a run from a small kick over the
    first sixth's (inf: the run blew up)."""
    te = np.linspace(0.0, t_end, 1501)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", g.errors.GimbalWarning)
        r = g.simulate(P, _POSE, [1e-3, 1e-3, 1e-3], (0.0, t_end), t_eval=te, motors=_MOTOR,
                       controller=ctl, rtol=1e-8, atol=1e-11)  # fmt: skip
    if not r.success:
        return math.inf
    dev = np.max(np.abs(r.qd), axis=1)
    n = len(te) // 6
    return float(dev[-n:].max() / dev[:n].max())


@needs_control
@pytest.mark.parametrize("chain", [
    {"gyro_lowpass": LowPass(120.0, order=2)},
    {"notches": (Notch(60.0, 15.0, -30.0),)},
    {"dterm_lowpass": LowPass(100.0)},
    {"kp": (20.0, 14.0, 26.0), "kd": (0.5, 0.35, 0.7)},
], ids=["gyro-lowpass", "notch", "dterm-lowpass", "per-axis"])  # fmt: skip
def test_the_gain_margin_with_the_chain_is_where_the_simulated_loop_stops_decaying(chain):
    # The analysis's loop and the core's law are one design (the same biquads): x0.8 of the
    # gain margin decays in simulate, x1.25 grows.
    ctl = dataclasses.replace(_FOLLOW, **chain)
    la = control.analyze(P, _MOTOR, ctl, _POSE)
    assert la.stable and math.isfinite(la.gain_margin)
    plain = control.analyze(P, _MOTOR, _FOLLOW, _POSE)
    assert la.gain_margin != plain.gain_margin
    s = 10 ** (la.gain_margin / 20)
    t_end = max(0.25, 25.0 / la.gain_margin_frequency)
    assert _growth(_scaled(ctl, 0.8 * s), t_end) < 0.5
    assert _growth(_scaled(ctl, 1.25 * s), t_end) > 5.0


def test_a_studys_metadata_keeps_the_gains_per_axis_and_the_chain():
    # It dropped every tuple (for the profiles): gains per axis and the notches went missing.
    c = AttitudeController(kp=(20.0, 18.0, 12.0), kd=0.5, notches=[Notch(80.0, 10.0)],
                           gyro_lowpass=LowPass(100.0), target="point", direction=[1, 0, 0])
    d = control.describe(MOTOR, c)["controller"]
    assert isinstance(d, dict)
    assert d["kp"] == (20.0, 18.0, 12.0) and d["kd"] == 0.5
    assert d["notches"] == ({"centre": 80.0, "width": 10.0, "depth": -30.0},)
    assert d["gyro_lowpass"] == {"cutoff": 100.0, "order": 1, "q": 1.0 / math.sqrt(2.0)}
    assert "direction" not in d  # profiles stay out
