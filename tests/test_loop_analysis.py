"""The loop analysis (gimbal_rs.control.analyze, issue 25) checked against the nonlinear
simulation, not against itself: the isolation against small-amplitude sine-dwells of the handle
through ``simulate`` (the camera's complex response fitted at the drive frequency), the gain
margin against the gain scale at which the simulated loop stops decaying (x0.8 of it decays,
x1.25 grows), the step metrics against a simulated reference step; then python-control's own
margins, zero-order hold and disk margins as cross-checks, the structured singular value
against its closed forms, and the typed errors."""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, profiles
from gimbal_rs.control import loop
from gimbal_rs.errors import GimbalError, InvalidParameterError

ct = pytest.importorskip("control")

PARAMS = g.GimbalParams.balanced()
#: The shipped stabilised study's motor without its Coulomb friction (whose slope at rest,
#: coulomb / coulomb_width, is what a linearisation sees; a sine-dwell of a few mrad drives the
#: joints far beyond the 0.01 rad/s width, where it is a constant torque, not a damper).
MOTOR = control.Motor(armature=2e-6, viscous=1e-3)
POSE = np.radians([0.0, 90.0, 0.0])
FOLLOW = control.AttitudeController(kp=20.0, kd=0.5, target="follow", follow_tau=0.5,
                                    rate=1000.0, feedforward="gravity")  # fmt: skip
SIM = {"rtol": 1e-9, "atol": 1e-12}


def _rotvec(r: np.ndarray) -> np.ndarray:
    """The small rotation vectors (world) of rotation matrices (n, 3, 3)."""
    return 0.5 * np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0],
                           r[:, 1, 0] - r[:, 0, 1]], axis=1)  # fmt: skip


def _dwell(ctl: control.Controller, f: float, axis: int, *, amp: float = 1e-3,
           settle: float = 1.0, periods: int = 8, pitch: float = 0.0) -> np.ndarray:  # fmt: skip
    """The camera's rotation (world x, y, z) per unit handle rotation about world ``axis``,
    fitted at the drive frequency f over whole periods after ``settle`` s (the handle pitched
    by ``pitch``: then only y is a single channel, the pitch itself)."""
    ch = ("roll", "pitch", "yaw")[axis]  # at zero roll, pitch and yaw: world x, y, z
    base = g.PrescribedBase(**{ch: profiles.sine(amp, f, offset=pitch if axis == 1 else 0.0)},
                            **({"pitch": pitch} if axis != 1 else {}))  # fmt: skip
    t1 = settle + periods / f
    te = np.concatenate([[0.0], np.linspace(settle, t1, 40 * periods + 1)])
    r = g.simulate(PARAMS, POSE, [0, 0, 0], (0.0, t1), base=base, t_eval=te, motors=MOTOR,
                   controller=ctl, **SIM)  # fmt: skip
    assert r.success
    th = _rotvec(r.R_C[1:] @ r.R_C[0].T)  # the camera's rotation from its start (the pose)
    te = te[1:]
    x = np.column_stack([np.sin(2 * np.pi * f * te), np.cos(2 * np.pi * f * te),
                         np.ones_like(te)])  # fmt: skip
    co, *_ = np.linalg.lstsq(x, th, rcond=None)
    # amp sin(wt) in, Re/Im of H: H amp sin(wt) = amp (Re H sin + Im H cos)
    return (co[0] + 1j * co[1]) / amp  # type: ignore[no-any-return]


@pytest.mark.parametrize("f", [2.0, 8.0, 40.0])
def test_isolation_matches_a_sine_dwell_of_the_handle(f: float) -> None:
    la = control.analyze(PARAMS, MOTOR, FOLLOW, POSE)
    iso = la.isolation(f)[0]
    assert iso.shape == (3, 3)
    for axis in range(3):
        # The follow filter's own transient (0.5 s) has to pass before yaw's dwell is steady.
        h = _dwell(FOLLOW, f, axis, settle=4.0 if axis == 2 else 1.0)
        assert np.max(np.abs(h - iso[:, axis])) < 2e-4 * max(1.0, np.max(np.abs(iso))) + 2e-6


def test_isolation_of_a_slow_loop_is_the_fundamental_of_the_sampled_response() -> None:
    """At 200 Hz a 60 Hz handle rotation is a third of the way to Nyquist: the camera's motion
    between samples (what the hold does) matters, and the fundamental is what a dwell fits."""
    ctl = control.AttitudeController(kp=2.0, kd=0.05, target="hold", rate=200.0,
                                      feedforward="gravity")  # fmt: skip
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    assert la.stable
    for f in (23.0, 61.0):
        iso = la.isolation([f])[0]
        for axis in (0, 2):
            h = _dwell(ctl, f, axis, settle=3.0, periods=12)  # psi settles in ~1.2 s
            assert np.max(np.abs(h - iso[:, axis])) < 2e-4 * max(1.0, np.max(np.abs(iso)))


@pytest.mark.parametrize("ctl, axes, pitch, settle", [
    (dataclasses.replace(FOLLOW, feedforward="computed_torque"), (0, 2), 0.0, 3.0),
    (control.JointPID(kp=3.0, ki=6.0, kd=0.05, reference=list(POSE), rate=500.0,
                      feedforward="gravity"), (0, 1), 0.0, 3.0),
    (dataclasses.replace(FOLLOW, target="hold", ki=40.0), (1,), 0.3, 3.0),
    (dataclasses.replace(FOLLOW, target="hold", ki=40.0, feedforward="none"), (1, 2), 0.0, 6.0),
], ids=["computed-torque", "joint-pid", "tilted-handle-integral",
        "integral-holds-gravity"])  # fmt: skip
def test_isolation_of_other_laws_and_feedforwards_matches_their_dwell(
        ctl: control.Controller, axes: tuple[int, ...], pitch: float,
        settle: float) -> None:  # fmt: skip
    """The computed-torque feed-forward (it cancels the handle's acceleration, sampled), a joint
    PID (the joints hold their angles: the camera turns with the handle), a handle pitched
    0.3 rad with integral action, and the integrators holding phi against gravity (no
    feed-forward: their world torque, mapped through joint axes the handle's rotation turns,
    passes the handle's rotation to the joints; the run starts with them empty, so the camera
    sags before they fill), each against its sine-dwell at 9 Hz."""
    la = control.analyze(PARAMS, MOTOR, ctl, POSE, base=g.FixedBase(theta=pitch))
    iso = la.isolation(9.0)[0]
    for axis in axes:
        h = _dwell(ctl, 9.0, axis, settle=settle, pitch=pitch)
        assert np.max(np.abs(h - iso[:, axis])) < 2e-4 * max(1.0, np.max(np.abs(iso)))


def test_isolation_of_the_continuous_loop_matches_its_dwell() -> None:
    ctl = dataclasses.replace(FOLLOW, rate=None, target="hold")
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    iso = la.isolation(12.0)[0]
    h = _dwell(ctl, 12.0, 1)
    assert np.max(np.abs(h - iso[:, 1])) < 2e-4


def _scaled(ctl: control.Controller, s: float) -> control.Controller:
    def k(v: object) -> object:
        return tuple(float(x) * s for x in v) if isinstance(v, tuple) else float(v) * s  # type: ignore[arg-type]

    return dataclasses.replace(ctl, kp=k(ctl.kp), ki=k(ctl.ki), kd=k(ctl.kd))  # type: ignore[attr-defined]


def _growth(ctl: control.Controller, t_end: float) -> float:
    """How much the joint rates grow from a small kick: the largest over the last sixth of
    the run over the largest over the first sixth (a run that blows up and stops: inf)."""
    te = np.linspace(0.0, t_end, 1501)
    with warnings.catch_warnings():
        # simulate warns of the sampled loop it finds unstable: that is the point here.
        warnings.simplefilter("ignore", g.errors.GimbalWarning)
        r = g.simulate(PARAMS, POSE, [1e-3, 1e-3, 1e-3], (0.0, t_end), t_eval=te,
                       motors=MOTOR, controller=ctl, rtol=1e-8, atol=1e-11)  # fmt: skip
    if not r.success:
        return math.inf
    dev = np.max(np.abs(r.qd), axis=1)
    n = len(te) // 6
    return float(dev[-n:].max() / dev[:n].max())


@pytest.mark.parametrize("ctl", [
    FOLLOW,
    control.AttitudeController(kp=2.0, ki=4.0, kd=0.05, target="hold", rate=250.0,
                               delay=True, feedforward="gravity"),
    control.AttitudeController(kp=20.0, ki=40.0, kd=0.5, target="hold", rate=250.0,
                               delay=True, feedforward="gravity"),  # unstable: margin < 0
    control.JointPID(kp=3.0, kd=0.05, reference=list(POSE), rate=200.0,
                     feedforward="gravity"),
], ids=["follow-1kHz", "pid-250Hz-delay", "unstable-250Hz", "joint-200Hz"])  # fmt: skip
def test_gain_margin_is_where_the_simulated_loop_stops_decaying(ctl: control.Controller) -> None:
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    assert math.isfinite(la.gain_margin)
    assert (la.gain_margin > 0) == la.stable
    s = 10 ** (la.gain_margin / 20)
    t_end = max(0.25, 25.0 / la.gain_margin_frequency)  # 25 periods of the critical mode
    assert _growth(_scaled(ctl, 0.8 * s), t_end) < 0.2
    assert _growth(_scaled(ctl, 1.25 * s), t_end) > 5.0


def test_step_metrics_match_a_simulated_reference_step() -> None:
    kp, kd, rate = 3.0, 0.05, 200.0
    ctl = control.JointPID(kp=kp, kd=kd, reference=list(POSE), rate=rate, feedforward="gravity")
    st = control.analyze(PARAMS, MOTOR, ctl, POSE).step()
    assert st.axes == ("rho", "phi", "psi")
    amp, t_step = 1e-4, 0.1025  # between two samples: the loop sees it at the next one
    for j in (0, 2):
        ref = [float(x) for x in POSE]
        ref_j = profiles.step(t_step, ref[j] + amp, v0=ref[j])
        r_ctl = dataclasses.replace(ctl, reference=[ref_j if i == j else ref[i]
                                                    for i in range(3)])  # fmt: skip
        t_end = t_step + 1.5
        te = t_step + 0.0025 + np.arange(0.0, 1.5, 1 / rate)  # the samples after the step
        r = g.simulate(PARAMS, POSE, [0, 0, 0], (0.0, t_end), t_eval=te, motors=MOTOR,
                       controller=r_ctl, **SIM)  # fmt: skip
        y = (r.q[:, j] - POSE[j]) / amp
        over = 100 * (y.max() - 1.0)  # the feed-forward holds any pose: it settles at 1
        assert st.overshoot[j] == pytest.approx(over, abs=0.05)
        assert st.peak[j] == pytest.approx(y.max(), rel=1e-3)


# ---------------------------------------------------------------------------------------------
# Cross-checks with python-control and closed forms
# ---------------------------------------------------------------------------------------------
def _axis_ss(la: loop.LoopAnalysis, i: int) -> object:
    """L_i (the other loops closed) as a python-control state space."""
    lp = la._loop
    o = [j for j in range(3) if j != i]
    a = lp.A + lp.B[:, o] @ lp.C[o, :]
    return ct.ss(a, lp.B[:, [i]], -lp.C[[i], :], 0, lp.dt)


@pytest.mark.parametrize("ctl", [
    FOLLOW,
    control.AttitudeController(kp=2.0, ki=4.0, kd=0.05, target="hold", rate=250.0,
                               delay=True, feedforward="gravity"),
    dataclasses.replace(FOLLOW, rate=None, target="hold", ki=10.0),
], ids=["follow-1kHz", "pid-250Hz-delay", "continuous-pid"])  # fmt: skip
def test_loop_at_a_time_margins_agree_with_python_control(ctl: control.Controller) -> None:
    """python-control's margins of each axis's loop from its frequency response (FRD: its
    margins of the 13-state discrete state space itself go through a polynomial transfer
    function, whose roots here are numerical noise), and a Nyquist-frequency gain margin from
    its own evaluation of L at z = -1."""
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    lp = la._loop
    top = math.pi / lp.dt if lp.dt else 1e5
    w = np.geomspace(1e-2, top * (1 - 1e-9), 3000)
    for i, m in enumerate(la.loop_margins):
        sys_i = _axis_ss(la, i)
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.frd(sys_i, w), returnall=True)
        up = [(float(x), float(f)) for x, f in zip(gm, wpc, strict=True) if x > 1.0]
        if up:
            x, f = min(up)
            assert m.gain_margin == pytest.approx(20 * math.log10(x), abs=1e-3)
            assert m.gain_frequency == pytest.approx(f / (2 * math.pi), rel=1e-3)
        elif lp.dt and m.gain_frequency == pytest.approx(0.5 / lp.dt):
            lm1 = complex(np.squeeze(sys_i(-1.0)))
            assert lm1.real < 0 and abs(lm1.imag) < 1e-9
            assert m.gain_margin == pytest.approx(-20 * math.log10(abs(lm1)), abs=1e-9)
        else:
            assert math.isinf(m.gain_margin)
        k = int(np.argmin(np.abs(np.asarray(pm) - m.phase_margin)))
        assert m.phase_margin == pytest.approx(float(pm[k]), abs=1e-3)
        assert m.phase_frequency == pytest.approx(float(wgc[k]) / (2 * math.pi), rel=1e-4)
        # python-control's SISO disk margin on a dense grid up to Nyquist: a grid can only miss
        # some of the peak of |S - 1/2| (its alpha is at least the refined one, and close)
        dm, _, _ = ct.disk_margins(sys_i, w[::2])
        assert dm * (1 - 2e-3) <= m.disk_margin <= dm * (1 + 1e-9)


def test_all_axes_margins_equal_the_one_loop_when_one_joint_is_driven() -> None:
    ctl = control.JointPID(kp=[0.0, 3.0, 0.0], ki=[0.0, 6.0, 0.0], kd=[0.0, 0.05, 0.0],
                           reference=list(POSE), rate=200.0, feedforward="gravity")  # fmt: skip
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    m = la.loop_margins[1]
    assert la.gain_margin == pytest.approx(m.gain_margin, abs=1e-4)
    assert la.phase_margin == pytest.approx(m.phase_margin, abs=1e-4)
    assert la.disk_margin == pytest.approx(m.disk_margin, rel=1e-6)
    assert math.isinf(la.loop_margins[0].gain_margin)  # rho and psi are not driven


def test_phase_margin_is_where_the_turned_closed_loop_reaches_the_boundary() -> None:
    la = control.analyze(PARAMS, MOTOR, FOLLOW, POSE)
    lp = la._loop
    for d, sign in ((-0.05, -1), (0.05, 1)):
        turn = np.exp(-1j * math.radians(la.phase_margin + d))
        lam = np.linalg.eigvals(lp.A + turn * lp.B @ lp.C)
        assert np.sign(np.max(np.abs(lam)) - 1.0) == sign
    lam = np.linalg.eigvals(lp.A + np.exp(-1j * math.radians(la.phase_margin)) * lp.B @ lp.C)
    k = int(np.argmax(np.abs(lam)))
    freq = abs(np.angle(lam[k])) / (2 * math.pi * lp.dt)
    assert freq == pytest.approx(la.phase_margin_frequency, rel=1e-3)


@pytest.mark.parametrize("ctl", [FOLLOW, control.AttitudeController(
    kp=2.0, ki=4.0, kd=0.05, target="hold", rate=250.0, delay=True, feedforward="gravity")],
    ids=["follow-1kHz", "pid-250Hz-delay"])  # fmt: skip
def test_the_disk_margin_holds_for_independent_perturbations_of_every_loop(
        ctl: control.Controller) -> None:  # fmt: skip
    """Inside the multi-loop disk (each loop's gain times (1 + d/2) / (1 - d/2), |d| < alpha,
    independently) the closed loop's eigenvalues stay inside the unit circle."""
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    lp = la._loop
    rng = np.random.default_rng(3)
    for _ in range(150):
        d = 0.999 * la.disk_margin * np.sqrt(rng.uniform(size=3)) * np.exp(
            2j * np.pi * rng.uniform(size=3))
        f = (1 + d / 2) / (1 - d / 2)
        lam = np.linalg.eigvals(lp.A + lp.B @ (f[:, None] * lp.C))
        assert np.max(np.abs(lam)) < 1 + 1e-9
    # and the disk-based gain and phase margins follow from alpha
    a = la.disk_margin
    assert la.disk_gain_margin == pytest.approx(20 * math.log10((1 + a / 2) / (1 - a / 2)))
    assert la.disk_phase_margin == pytest.approx(math.degrees(2 * math.atan(a / 2)))
    assert la.disk_margin <= min(m.disk_margin for m in la.loop_margins) * (1 + 1e-9)


def test_zero_order_hold_is_python_controls_sample_system() -> None:
    la = control.analyze(PARAMS, MOTOR, FOLLOW, POSE)
    a, b = la.A, la.B
    phi, gam = loop._zoh(a, b, 1e-3)
    d = ct.sample_system(ct.ss(a, b, np.eye(6), 0), 1e-3, "zoh")
    assert np.allclose(phi, d.A, rtol=1e-12, atol=1e-14)
    assert np.allclose(gam, d.B, rtol=1e-12, atol=1e-14)


def test_mu_against_its_closed_forms() -> None:
    rng = np.random.default_rng(7)
    a = rng.normal(size=3) + 1j * rng.normal(size=3)
    b = rng.normal(size=3) + 1j * rng.normal(size=3)
    # rank one: mu(a b^H) = sum |a_i| |b_i|
    assert loop._mu(np.outer(a, b.conj())) == pytest.approx(float(np.sum(np.abs(a * b))), rel=1e-6)
    d = np.diag(a)
    assert loop._mu(d) == pytest.approx(float(np.max(np.abs(a))), rel=1e-9)
    for _ in range(20):
        m = rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3))
        mu = loop._mu(m)
        assert max(abs(np.linalg.eigvals(m))) <= mu * (1 + 1e-9)
        assert mu <= np.linalg.svd(m, compute_uv=False)[0] * (1 + 1e-12)


def _forcing(roll: float, pitch: float, yaw: float,
             acc: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:  # fmt: skip
    b = g.PrescribedBase(roll=profiles.polynomial(roll, 0, acc[0] / 2),
                         pitch=profiles.polynomial(pitch, 0, acc[1] / 2),
                         yaw=profiles.polynomial(yaw, 0, acc[2] / 2))  # fmt: skip
    return g.forcing(PARAMS, POSE, [0, 0, 0], base=b)


@pytest.mark.parametrize("pitch, cols", [(0.0, (0, 1, 2)), (0.3, (1, 2))])
def test_the_plant_is_the_cores_forcing_differenced(pitch: float, cols: tuple[int, ...]) -> None:
    """The handle-rotation terms (gravity turned, taken by linearity; the angular
    acceleration) against Richardson-extrapolated central differences of the core's forcing.
    A world rotation about y is a change of pitch, about z of yaw, and (level) about x of roll."""
    base = g.FixedBase(theta=pitch)
    pl = control.analyze(PARAMS, MOTOR, FOLLOW, POSE, base=base)._loop.plant
    for col in cols:
        e = np.eye(3)[col]

        def c(h: float, e: np.ndarray = e) -> np.ndarray:
            return (_forcing(h * e[0], pitch + h * e[1], h * e[2])
                    - _forcing(-h * e[0], pitch - h * e[1], -h * e[2])) / (2 * h)  # fmt: skip

        fd = (4 * c(5e-4) - c(1e-3)) / 3
        assert np.allclose(pl.G[:, col], fd, rtol=1e-7, atol=1e-10)
        acc = (float(e[0]), float(e[1]), float(e[2]))
        d = _forcing(0, pitch, 0, acc) - _forcing(0, pitch, 0)
        assert np.allclose(pl.D[:, col], d, rtol=1e-9, atol=1e-13)
    assert np.allclose(pl.tau0, -g.forcing(PARAMS, POSE, [0, 0, 0], base=base), atol=1e-14)


def test_a_one_sample_filter_on_the_command_is_the_firmware_delay() -> None:
    """The command path's discrete filters (where the firmware's signal chain plugs in): z^-1
    on the law's output is the controller's own one-sample delay (no feed-forward to delay)."""
    ctl = control.AttitudeController(kp=0.2, ki=0.1, kd=0.005, target="hold", rate=250.0)
    # every mass where the axes meet: no pose needs a holding torque (nothing to feed forward)
    params = g.GimbalParams(L1a=0.0, L1b=0.0, L2a=0.0, L2b=0.0, camera_offset=[0.0, 0.0, 0.0],
                            Ic=np.eye(3) * 0.004, damping=[0.0, 0.0, 0.0])  # fmt: skip
    delayed = control.analyze(params, MOTOR, dataclasses.replace(ctl, delay=True), POSE)
    filtered = loop._analyze(params, MOTOR, ctl, POSE, None, filters=[([1.0], [1.0, 0.0])])
    assert delayed.stable and np.isfinite(delayed.gain_margin)
    assert filtered.gain_margin == pytest.approx(delayed.gain_margin, abs=1e-7)
    assert filtered.phase_margin == pytest.approx(delayed.phase_margin, abs=1e-7)
    f = [1.0, 10.0, 100.0]
    assert np.allclose(filtered.isolation(f), delayed.isolation(f), atol=1e-10)


def test_at_gimbal_lock_the_axis_no_motor_turns_has_no_bandwidth() -> None:
    """At phi = 0 the motor axes are z, x, z: nothing turns the camera about world y, so S is
    1 there at every frequency and the loop has no disturbance-rejection bandwidth."""
    ctl = control.AttitudeController(kp=20.0, kd=0.5, rate=1000.0)
    la = control.analyze(PARAMS, MOTOR, ctl, [0.0, 0.0, 0.0])
    assert la.stable and la.bandwidth == 0.0
    s = la.frequency_response([0.1, 1.0, 10.0]).S
    assert np.allclose(np.abs(s[:, 1, 1]), 1.0, atol=1e-9)


def test_a_50_hz_loop_is_unstable_and_says_how_far() -> None:
    """The issue's 50 Hz loop (9 deg RMS): unstable, with the factor its gains must come down
    by; every closed-loop pole of this loop is real (their logarithm once warned)."""
    ctl = dataclasses.replace(FOLLOW, rate=50.0, target="hold")
    shipped = control.Motor(torque_limit=1.2, armature=2e-6, viscous=1e-3, coulomb=5e-3)
    la = control.analyze(PARAMS, shipped, ctl, POSE)
    assert not la.stable and la.gain_margin < 0 and la.poles.dtype == complex
    assert np.all(la.poles.imag == 0)
    la = control.analyze(PARAMS, MOTOR, ctl, POSE)
    assert not la.stable and la.gain_margin < 0
    assert _growth(_scaled(ctl, 0.8 * 10 ** (la.gain_margin / 20)), 2.0) < 0.2


def test_continuous_pd_has_no_finite_gain_margin() -> None:
    la = control.analyze(PARAMS, MOTOR, dataclasses.replace(FOLLOW, rate=None), POSE)
    assert la.stable and math.isinf(la.gain_margin) and 0 < la.phase_margin < 180
    assert la.rate is None


def test_figures_mark_the_margins() -> None:
    import matplotlib

    matplotlib.use("Agg")
    la = control.analyze(PARAMS, MOTOR, FOLLOW, POSE)
    fig = la.bode()
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("PM ") for t in texts)  # at the crossover
    # each axis's margins in the legend (the gain margins often share Nyquist's frequency)
    m = la.loop_margins[0]
    assert f"L x: GM {m.gain_margin:.1f} dB, PM {m.phase_margin:.1f} deg" in legend
    fig2 = la.nyquist()
    assert any("disk margin" in str(t.get_text()) for t in fig2.axes[0].get_legend().get_texts())
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(fig2)


def test_frequency_response_is_consistent() -> None:
    la = control.analyze(PARAMS, MOTOR, FOLLOW, POSE)
    fr = la.frequency_response(np.array([1.0, 10.0, 100.0, 500.0]))
    eye = np.eye(3)
    assert np.allclose(fr.S @ (eye + fr.L), eye, atol=1e-9)
    assert np.allclose(fr.S + fr.T, eye)
    assert fr.L.shape == (4, 3, 3) and fr.axes == ("x", "y", "z")
    # the bandwidth: sigma_max(S) = 1/sqrt(2) there
    s = la.frequency_response(la.bandwidth).S[0]
    assert np.linalg.svd(s, compute_uv=False)[0] == pytest.approx(1 / math.sqrt(2), rel=1e-6)
    a, b, c, d = la.closed_loop()
    assert a.shape[0] == b.shape[0] == c.shape[1] and b.shape[1] == 6 and c.shape[0] == 9
    assert np.max(np.abs(np.linalg.eigvals(a))) < 1.0


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------
def _pid(**kw: object) -> control.JointPID:
    return control.JointPID(kp=3.0, kd=0.05, reference=list(POSE), feedforward="gravity", **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("call, match", [
    (lambda: control.analyze(PARAMS, MOTOR, None, POSE), "JointPID or AttitudeController"),
    (lambda: control.analyze(PARAMS, MOTOR, lambda t, y: (0, 0, 0), POSE), "custom|JointPID"),
    (lambda: control.analyze(PARAMS, "motor", FOLLOW, POSE), "motors"),
    (lambda: control.analyze("p", MOTOR, FOLLOW, POSE), "GimbalParams"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, [0, 1]), "3 joint angles"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, [0, np.nan, 0]), "NaN"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE, base=g.ForceDrivenBase()),
     "force-driven"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE, base="fixed"), "base must be"),
    (lambda: control.analyze(PARAMS, MOTOR, _pid(), POSE + 0.1), "reference"),
    (lambda: control.analyze(PARAMS, MOTOR, dataclasses.replace(
        FOLLOW, target="hold", orientation=np.eye(3)), POSE), "hold target"),
    (lambda: control.analyze(PARAMS, MOTOR, dataclasses.replace(
        FOLLOW, target="point", direction=[0.0, 1.0, 0.0]), POSE), "pointing direction"),
    (lambda: control.analyze(PARAMS, MOTOR, dataclasses.replace(
        FOLLOW, feedforward="none"), POSE), "does not supply"),
    (lambda: control.analyze(PARAMS, control.Motor(torque_limit=0.1), FOLLOW, POSE),
     "beyond its motor's limit"),
    (lambda: control.analyze(PARAMS, MOTOR, dataclasses.replace(FOLLOW, rate=None, delay=True),
                             POSE), "sampled controller"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE).frequency_response(600.0), "Nyquist"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE).frequency_response([0.0]), "> 0"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE).isolation("fast"), "frequencies"),
    (lambda: control.analyze(PARAMS, MOTOR, FOLLOW, POSE).isolation([1.0, np.inf]), "infinite"),
])  # fmt: skip
def test_bad_input_is_a_typed_error(call: object, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        call()  # type: ignore[operator]


def test_without_python_control_the_error_says_how_to_install_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(GimbalError, match=r'pip install "gimbal_rs\[control\]"'):
        control.analyze(PARAMS, MOTOR, FOLLOW, POSE)


def test_the_gain_margin_goes_through_0_db_at_the_stability_boundary():
    # Just below its stable rate a delayed PD loop raised a bare ValueError (math.log10 of a
    # negative factor: a crossing of L's positive real axis was taken as a gain margin).
    p = g.GimbalParams.balanced()
    m = control.Motor(viscous=0.0, coulomb=0.0)
    margins = []
    for f in (0.985, 0.99, 0.995, 1.01):
        c = control.JointPID(kp=20.0, kd=0.5, reference=(0.0, 1.2, 0.3), feedforward="gravity",
                             delay=True, rate=f * 423.0)  # fmt: skip
        la = control.analyze(p, m, c, [0.0, 1.2, 0.3])
        assert la.stable == (la.gain_margin > 0), (f, la.gain_margin)
        margins.append(la.gain_margin)
    assert margins == sorted(margins) and abs(margins[1]) < 0.2
