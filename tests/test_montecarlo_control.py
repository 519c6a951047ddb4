"""Monte Carlo with motors on: motors and a sampled or continuous controller in every sample (the
same numbers as simulate), laws over their numbers drawn reproducibly per sample, clear
refusals, and the transmissibility study through the lanes."""

from __future__ import annotations

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control as c
from gimbal_rs import montecarlo as mc
from gimbal_rs.errors import InvalidParameterError

BAL = g.GimbalParams.balanced()
MOTOR = c.Motor(torque_limit=0.5, armature=2e-5, viscous=1e-3, coulomb=2e-3, kt=0.08,
                resistance=6.0)  # fmt: skip
FOLLOW = c.AttitudeController(kp=2.0, kd=0.15, target="follow", rate=1000.0)
SHORT = {"t_end": 0.3, "seed": 3}


def _same(a: mc.MonteCarloResult, b: mc.MonteCarloResult, rows=slice(None)) -> None:
    for k, v in a.table.items():
        w = b.table[k]
        if v.dtype.kind == "O":
            assert list(v[rows]) == list(w), k
        else:
            np.testing.assert_array_equal(v[rows], w, err_msg=k)


@pytest.mark.parametrize(
    "controller",
    [
        c.AttitudeController(kp=2.0, kd=0.15, target="follow", rate=1000.0, delay=True),
        c.JointPID(
            kp=[1.0, 2.0, 1.5],
            ki=0.5,
            kd=0.1,
            reference=[0.0, 0.3, 0.0],
            rate=500.0,
            feedforward="gravity",
        ),  # fmt: skip
        # Continuous: evaluated at every evaluation of the right-hand side, in the lanes too.
        c.AttitudeController(kp=2.0, kd=0.15, target="hold", rate=None, feedforward="gravity"),
        c.JointPID(kp=[1.0, 2.0, 1.5], kd=0.1, reference=[0.0, 0.3, 0.0], rate=None),
    ],
)
def test_a_controlled_batch_sample_is_the_run_simulate_makes(controller):
    # The lanes sample the controller and apply the motors as simulate does: the same bits.
    base = g.PrescribedBase(roll=g.profiles.sine(0.05, 3.0), pz=g.profiles.sine(0.01, 2.0))
    te = np.linspace(0.0, 0.3, 31)
    q0 = np.array([[0.1, 0.2, 0.0], [0.0, 0.3, 0.1], [0.2, -0.1, 0.05]])
    r = mc.run_batch(BAL, q0, base=base, t_end=0.3, t_eval=te, trajectories=True,
                     motors=MOTOR, controller=controller)  # fmt: skip
    assert r.ok.all() and r.trajectories is not None
    col = {n: k for k, n in enumerate(r.trajectory_names)}
    for i in range(len(q0)):
        s = g.simulate(BAL, q0[i], np.zeros(3), (0.0, 0.3), base=base, t_eval=te, motors=MOTOR,
                       controller=controller)  # fmt: skip
        assert (r["nfev"][i], r["n_accepted"][i]) == (s.nfev, s.n_accepted)
        np.testing.assert_array_equal(r.trajectories[i][:, [col["rho"], col["phi"], col["psi"]]],
                                      s.q)  # fmt: skip


def test_a_continuous_law_that_fails_in_the_lanes_fails_the_sample_as_simulate_does():
    # The pointing direction drops to zero length at t = 0.1: simulate raises the law's own
    # error at the first evaluation past it; the lanes fail that sample with the same error
    # (not a NaN command, which the motors' torque limit would clip to a finite torque).
    drop = g.profiles.step(0.1, 0.0, v0=1.0)
    point = c.AttitudeController(kp=2.0, kd=0.15, target="point", rate=None,
                                 direction=[drop, 0.0, 0.0])  # fmt: skip
    q0 = np.array([[0.1, 0.2, 0.0], [0.0, 0.3, 0.1], [0.2, -0.1, 0.05]])
    for method in ("RK45", "DOP853"):
        r = mc.run_batch(BAL, q0, t_end=0.3, motors=MOTOR, controller=point, method=method)
        for i in range(len(q0)):
            with pytest.raises(InvalidParameterError) as e:
                g.simulate(BAL, q0[i], np.zeros(3), (0.0, 0.3), motors=MOTOR, controller=point,
                           method=method)  # fmt: skip
            assert "controller.direction" in str(e.value)
            assert r["status"][i] == mc.STATUS["model_error"], (method, i)
            assert r["message"][i] == str(e.value), (method, i)


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_motors_on_hold_the_camera_far_steadier_than_motors_off():
    # The same hands (common random numbers), 5 s each: unpowered, the camera swings on its
    # joints by many degrees; the follow controller keeps it within about a degree.
    off = g.monte_carlo(BAL, 8, seed=1)
    on = g.monte_carlo(BAL, 8, seed=1, motors=MOTOR, controller=FOLLOW)
    assert off.ok.all() and on.ok.all()
    assert np.median(on["camera_jitter_rms"]) < 0.2 * np.median(off["camera_jitter_rms"])
    assert np.max(on["camera_jitter_rms"]) < np.radians(3.0)


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_varied_control_numbers_are_drawn_per_sample_and_reproducible():
    vary = {
        "mc": mc.normal(0.8, 0.02),
        "controller.kp": mc.uniform(1.0, 3.0),
        "motors.torque_limit": mc.uniform(0.2, 0.6),
        "motors.phi.kt": mc.choice([0.05, 0.1]),
        "controller.noise.gyro": mc.uniform(0.0, 0.01),
    }
    a = g.monte_carlo(BAL, 6, vary=vary, motors=MOTOR, controller=FOLLOW, **SHORT)
    assert a.ok.all()
    kp, lim = a["param.controller.kp"], a["param.motors.torque_limit"]
    assert np.all((kp >= 1.0) & (kp < 3.0)) and np.all((lim >= 0.2) & (lim < 0.6))
    assert set(a["param.motors.phi.kt"]) <= {0.05, 0.1} and len(set(kp)) == 6
    # Sample i depends only on (seed, i): not on n or start.
    b = g.monte_carlo(BAL, 2, start=3, vary=vary, motors=MOTOR, controller=FOLLOW, **SHORT)
    _same(a, b, rows=slice(3, 5))
    # A different key's law does not change the draws of the others (streams keyed by name).
    vary2 = {**vary, "motors.phi.kt": mc.choice([0.2, 0.3])}
    d = g.monte_carlo(BAL, 6, vary=vary2, motors=MOTOR, controller=FOLLOW, **SHORT)
    np.testing.assert_array_equal(d["param.controller.kp"], kp)
    assert a.meta["motors"][0]["torque_limit"] == 0.5
    assert a.meta["controller"]["kind"] == "AttitudeController"


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_a_drawn_number_changes_the_run_as_setting_it_does():
    # A varied torque limit is the run with that limit given: compare with run_batch.
    a = g.monte_carlo(BAL, 3, vary={"motors.torque_limit": mc.uniform(0.01, 0.03)},
                      motors=MOTOR, controller=FOLLOW, **SHORT)  # fmt: skip
    for i in range(3):
        lim = float(a["param.motors.torque_limit"][i])
        m = c.Motor(**{**MOTOR.__dict__, "torque_limit": lim})
        b = g.monte_carlo(BAL, 1, start=i, motors=m, controller=FOLLOW, **SHORT)
        for k in ("camera_jitter_rms", "nfev", "f_cam_peak"):
            assert a[k][i] == b[k][0], k


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_sensor_noise_differs_between_samples_but_not_between_runs():
    noisy = c.AttitudeController(kp=2.0, kd=0.15, target="hold", rate=1000.0,
                                 noise=c.SensorNoise(gyro=0.05, attitude=0.01, seed=4))  # fmt: skip
    quiet = c.AttitudeController(kp=2.0, kd=0.15, target="hold", rate=1000.0)
    still = mc.DisturbanceModel(components=())
    kw = {"disturbance": still, "motors": MOTOR, **SHORT}
    q = g.monte_carlo(BAL, 3, controller=quiet, **kw)
    a = g.monte_carlo(BAL, 3, controller=noisy, **kw)
    b = g.monte_carlo(BAL, 3, controller=noisy, **kw)
    _same(a, b)
    # No hand motion: without noise every sample is the same run; with it, each has its own.
    assert len(set(q["camera_rate_rms"])) == 1
    assert len(set(a["camera_rate_rms"])) == 3 and np.all(a["camera_rate_rms"] > 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"controller": lambda t, y: (0.0, 0.0, 0.0)}, "without Python"),
        ({"controller": c.CustomController(func=lambda t, y: (0, 0, 0), rate=100.0)}, "Python"),
        ({"vary": {"motors.kt": mc.uniform(0.1, 0.2)}}, "neither"),
        ({"motors": MOTOR, "vary": {"controller.kp": mc.uniform(1, 2)}}, "has none"),
        (
            {"motors": (MOTOR, None, None), "vary": {"motors.phi.viscous": mc.uniform(0, 1)}},
            "no motor",
        ),  # fmt: skip
        (
            {
                "motors": MOTOR,
                "controller": FOLLOW,
                "vary": {"controller.kp.rho": mc.uniform(1, 2)},
            },
            "per-joint",
        ),  # fmt: skip
        (
            {"motors": MOTOR, "controller": FOLLOW, "vary": {"controller.gain": mc.uniform(1, 2)}},
            "not a control number",
        ),  # fmt: skip
        ({"motors": c.Motor(), "vary": {"motors.resistance": mc.uniform(1, 2)}}, "without kt"),
    ],
)
def test_control_config_errors_are_clear(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        g.monte_carlo(BAL, 2, **{**SHORT, **kwargs})


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_a_drawn_limit_out_of_range_fails_that_sample_only():
    r = g.monte_carlo(BAL, 8, vary={"motors.torque_limit": mc.uniform(-0.5, 0.5)},
                      motors=MOTOR, controller=FOLLOW, **SHORT)  # fmt: skip
    # A sample whose drawn limit is <= 0 fails with the reason; the others run.
    bad = ~r.ok
    assert bad.any() and (~bad).any()
    assert all("torque_limit" in m and "must be > 0" in m for m in r["message"][bad])
    assert np.all(r["param.motors.torque_limit"][~bad] > 0)


def test_motor_statistics_are_the_integrals_of_simulates_control_record():
    # Zero-order hold: each step holds the torque it starts with, so the RMS torque, the time
    # saturated and the mean power are the exact integrals of the held commands over the run.
    weak = c.Motor(torque_limit=0.05, armature=2e-5, viscous=1e-3, kt=0.08, resistance=6.0)
    motors = (weak, weak, None)  # psi without a motor: its command passes through
    base = g.PrescribedBase(roll=g.profiles.sine(0.2, 3.0), pz=g.profiles.sine(0.01, 2.0),
                            yaw=g.profiles.sine(0.3, 1.0))  # fmt: skip
    q0 = np.array([[0.1, 0.2, 0.0]])
    r = mc.run_batch(BAL, q0, base=base, t_end=0.5, motors=motors, controller=FOLLOW)
    s = g.simulate(BAL, q0[0], np.zeros(3), (0.0, 0.5), base=base, motors=motors,
                   controller=FOLLOW)  # fmt: skip
    ct, dt, span = s.control, np.diff(s.t), s.t[-1] - s.t[0]
    assert ct is not None and r.ok.all()
    # simulate's record at t shows the command in effect just before t: the one held over
    # the step ending at t.
    tau = ct.tau[1:]
    for j, n in enumerate(("rho", "phi", "psi")):
        rms = np.sqrt(np.sum(tau[:, j] ** 2 * dt) / span)
        np.testing.assert_allclose(r[f"torque_rms_{n}"][0], rms, rtol=1e-12)
        assert r[f"torque_peak_{n}"][0] == np.abs(ct.tau[:, j]).max()
        sat = np.sum(ct.saturated[1:, j] * dt)
        np.testing.assert_allclose(r[f"saturated_time_{n}"][0], sat, rtol=1e-12, atol=1e-15)
    assert r["torque_peak_rho"][0] == 0.05 and r["saturated_time_phi"][0] > 0.1
    assert r["saturated_time_psi"][0] == 0.0 and r["torque_peak_psi"][0] > 0.05
    # R i^2 + tau qd of the two motors with kt and R, at each step's start.
    p = sum(6.0 * (tau[:, j] / 0.08) ** 2 + tau[:, j] * s.qd[:-1, j] for j in (0, 1))
    np.testing.assert_allclose(r["power_mean"][0], np.sum(p * dt) / span, rtol=1e-12)
    np.testing.assert_allclose(r["power_peak"][0], max(0.0, ct.power.sum(axis=1).max()),
                               rtol=1e-12)  # fmt: skip
    # At output times (stats_at="t_eval") the statistics read what simulate's record reads
    # there (the command in effect just before each time), held over the interval that follows.
    rt = mc.run_batch(BAL, q0, base=base, t_end=0.5, motors=motors, controller=FOLLOW,
                      t_eval=s.t, stats_at="t_eval")  # fmt: skip
    left = ct.tau[:-1]
    for j, n in enumerate(("rho", "phi", "psi")):
        rms = np.sqrt(np.sum(left[:, j] ** 2 * dt) / span)
        np.testing.assert_allclose(rt[f"torque_rms_{n}"][0], rms, rtol=1e-12)
    p = sum(6.0 * (left[:, j] / 0.08) ** 2 + left[:, j] * s.qd[:-1, j] for j in (0, 1))
    np.testing.assert_allclose(rt["power_mean"][0], np.sum(p * dt) / span, rtol=1e-12)


def test_motors_off_report_no_torque_and_no_power():
    r = g.monte_carlo(BAL, 3, **SHORT)
    names = [f"{k}_{j}" for k in ("torque_rms", "torque_peak", "saturated_time")
             for j in ("rho", "phi", "psi")] + ["power_mean", "power_peak"]  # fmt: skip
    for n in names:
        assert np.all(r[n] == 0.0), n
        assert n in mc.METRICS


def test_the_shipped_stabilised_study_runs_from_the_command_line(tmp_path):
    from gimbal_rs import cli, montecarlo_cli

    cfg = montecarlo_cli.load_config("mc_stabilised")
    on_b, on_n, off_b, off_n = cfg.designs
    assert [d.label for d in cfg.designs] == [
        "balanced, motors on",
        "nose-heavy 15 mm, motors on",
        "balanced, motors off",
        "nose-heavy 15 mm, motors off",
    ]
    # Only the balance differs between the designs' bodies; every design has the same motors,
    # the motors-off designs no controller.
    assert all(d.params == on_b.params for d in cfg.designs)
    assert all(d.motors == on_b.motors and d.motors is not None for d in cfg.designs)
    assert on_b.controller == on_n.controller and off_b.controller is off_n.controller is None
    assert on_n.vary["camera_offset[0]"].args[0] == off_n.vary["camera_offset[0]"].args[0] == 0.015
    out = tmp_path / "mc"
    assert cli.main(["montecarlo", "mc_stabilised", "--n", "3", "--out", str(out), "-q"]) == 0
    summary = (out / "summary.md").read_text()
    assert "Motors (p50 / p95" in summary and "`power_mean`" in summary
    res = {d.label: mc.load_parquet(out / f"{montecarlo_cli._slug(d.label)}.parquet")
           for d in cfg.designs}  # fmt: skip
    assert all(r.ok.all() for r in res.values())
    on, off = res["balanced, motors on"], res["balanced, motors off"]
    assert np.all(on["torque_rms_phi"] > 0) and np.all(off["torque_rms_phi"] == 0)
    assert np.all(on["power_mean"] > 0) and np.all(off["power_mean"] == 0)
    # The same hands: the motors cut every sample's jitter.
    assert np.all(on["camera_jitter_rms"] < off["camera_jitter_rms"])


def test_a_lanes_transmissibility_point_is_the_simulate_one():
    # The study runs three Monte Carlo samples per frequency (the handle rotated about world x,
    # y, z); each is simulate's run to the bit, so the fitted 3x3 is too.
    from gimbal_rs.control import studies as cs

    fs = np.array([4.0, 12.0])
    res = cs.transmissibility(freqs=fs)
    bases, t_end, t = cs.transmissibility_runs(fs, 1.0)
    for key, ctl in (("off", None), ("on", cs.HOLD)):
        for i, f in enumerate(fs):
            rot = []
            for b in bases[3 * i : 3 * i + 3]:
                s = g.simulate(BAL, cs.TRANSMISSIBILITY_Q0, [0, 0, 0], (0.0, t_end), base=b,
                               t_eval=t, motors=cs.MOTOR, controller=ctl, rtol=1e-8,
                               atol=1e-10)  # fmt: skip
                rot.append(cs.orientations(b, t, s.q))
            r_h, r_c = (np.array([x[n] for x in rot]) for n in (0, 1))
            want = cs.transmissibility_matrix(t, r_h, r_c, float(f))
            assert np.array_equal(getattr(res, key)[i], want), (key, f)
    # The controller holds the camera: far less rotation about a tilting axis than with the
    # motors off (about the vertical the unpowered camera is free and stays behind too).
    on, off = (np.abs(np.diagonal(m, axis1=1, axis2=2)) for m in (res.on, res.off))
    assert np.all(on[:, :2] < 0.2 * off[:, :2])
