"""Issue 25's compliant joints: ``Motor(stiffness=K, stiffness_damping=c, encoder=...)``, a
torsional spring and damper between each motor's rotor (its ``armature``, then a body of its
own) and its link, the standard flexible-joint model (docs/MODEL.md, "Compliant joints")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import _core, control
from gimbal_rs import designer as D
from gimbal_rs import events as ev
from gimbal_rs.errors import InvalidParameterError

J = 2e-5  # a rotor's inertia, kg m^2


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        ({"stiffness": 30.0}, ["Motor.armature", "compliant", "> 0"]),
        ({"stiffness": 30.0, "armature": 0.0}, ["Motor.armature", "stiffness=None"]),
        ({"stiffness": 0.0, "armature": J}, ["Motor.stiffness", "> 0"]),
        ({"stiffness": -5.0, "armature": J}, ["Motor.stiffness", "> 0"]),
        ({"stiffness": math.inf, "armature": J}, ["Motor.stiffness", "finite"]),
        ({"stiffness": 1e14, "armature": J}, ["Motor.stiffness", "<= 1e13"]),
        ({"stiffness_damping": 0.1}, ["Motor.stiffness_damping", "stiffness too"]),
        ({"stiffness": 30.0, "armature": J, "stiffness_damping": -1.0},
         ["Motor.stiffness_damping", ">= 0"]),
        ({"stiffness": 30.0, "armature": J, "stiffness_damping": math.inf},
         ["Motor.stiffness_damping", "finite"]),
        ({"stiffness": 30.0, "armature": J, "stiffness_damping": math.nan},
         ["stiffness_damping", "NaN"]),
        ({"encoder": "stator"}, ["Motor.encoder", '"link"', '"rotor"']),
        ({"encoder": 1}, ["encoder", '"link"', '"rotor"']),
        ({"stiffness": "stiff", "armature": J}, ["stiffness"]),
    ],
)
def test_bad_compliance_is_refused_by_the_cores_one_rule(kw: dict, words: list[str]) -> None:
    with pytest.raises(InvalidParameterError) as e:
        control.Motor(**kw)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_a_compliant_motor_keeps_its_numbers_and_crosses_them_in_its_spec() -> None:
    m = control.Motor(armature=J, stiffness=30, stiffness_damping=0.02, encoder="rotor")
    assert m.compliant and m.stiffness == 30.0 and isinstance(m.stiffness, float)
    assert m.spec()[-3:] == (30.0, 0.02, "rotor")
    rigid = control.Motor(armature=J, encoder="rotor")
    assert not rigid.compliant and rigid.spec()[-3:] == (None, 0.0, "rotor")


SCENARIO = """
name = "compliant"
title = "t"
angle_unit = "deg"
[params]
preset = "balanced"
[initial]
phi = 90.0
[time]
t_end = 0.05
n_out = 6
[motors]
armature = 2e-5
stiffness = 40.0
stiffness_damping = 0.01
[motors.psi]
encoder = "rotor"
[motors.rho]
stiffness = 25.0
"""


def test_scenario_files_give_each_motor_its_compliance() -> None:
    from gimbal_rs.studies import loader

    sc = loader.loads(SCENARIO, source="c.toml")
    ms = sc.variants[0].simulate_kwargs()["motors"]
    assert [m.stiffness for m in ms] == [25.0, 40.0, 40.0]
    assert [m.stiffness_damping for m in ms] == [0.01] * 3
    assert [m.encoder for m in ms] == ["link", "link", "rotor"]
    for edit, words in [
        (('encoder = "rotor"', 'encoder = "hall"'), ["motors.psi", "encoder", '"rotor"']),
        (('encoder = "rotor"', "encoder = 2"), ["motors.psi.encoder", '"link"']),
        (("stiffness = 25.0", "stiffness = 0.0"), ["motors.rho.stiffness"]),
        (("armature = 2e-5\n", ""), ["motors.rho", "armature", "compliant"]),
    ]:
        with pytest.raises(InvalidParameterError) as e:
            loader.loads(SCENARIO.replace(*edit, 1), source="c.toml")
        for w in words:
            assert w in str(e.value), (w, str(e.value))


# -- the dynamics through simulate --------------------------------------------------------------

P = g.GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10])  # nose-heavy: gravity loads
FREE = dataclasses.replace(P, damping=(0.0, 0.0, 0.0))
Q0, QD0 = [0.1, 1.2, 0.3], [0.5, -0.3, 0.2]
TE = np.linspace(0.0, 0.4, 9)


def _springs(k: tuple[float, float, float] = (3.0, 2.0, 1.0), **kw: object) -> list:
    return [control.Motor(armature=J, stiffness=x, **kw) for x in k]  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
def test_an_undamped_unpowered_compliant_gimbal_conserves_its_energy(method: str) -> None:
    """E includes the rotors' kinetic energy J theta'^2 / 2 and the springs' K (theta - q)^2
    / 2: on a fixed base, without friction, damping or command, it is conserved. Without them
    (the links' energy alone) it is not: the springs exchange energy with the rotors."""
    res = g.simulate(FREE, Q0, QD0, (0.0, 0.4), motors=_springs(), t_eval=TE, method=method,
                     rtol=1e-11, atol=1e-12)  # fmt: skip
    assert res.status == 0
    assert res.energy_drift < 1e-9 * abs(res.E[0])
    c = res.control
    assert c is not None and c.rotor_kinetic is not None and c.spring_potential is not None
    links = res.E - c.rotor_kinetic - c.spring_potential
    assert np.max(np.abs(links - links[0])) > 1e3 * res.energy_drift
    assert np.max(c.spring_potential) > 0.0


def test_the_rotors_start_at_the_links_and_their_springs_carry_the_torque() -> None:
    ms = _springs(stiffness_damping=0.003)
    res = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=ms, t_eval=TE, rtol=1e-10, atol=1e-12)
    assert res.rotor_angle is not None and res.rotor_rate is not None
    np.testing.assert_array_equal(res.rotor_angle[0], Q0)
    np.testing.assert_array_equal(res.rotor_rate[0], QD0)
    assert np.max(np.abs(res.rotor_angle - res.q)) > 1e-3  # the rotors lag the links
    k = np.array([m.stiffness for m in ms])
    want = k * (res.rotor_angle - res.q) + 0.003 * (res.rotor_rate - res.qd)
    np.testing.assert_allclose(res.spring_torque, want, rtol=1e-14, atol=1e-18)
    names = [n for n in g.SimulationResult.__dict__ if n in _core.COMPLIANCE_OUTPUTS]
    assert sorted(names) == sorted(_core.COMPLIANCE_OUTPUTS)
    cols = res.table()
    assert all(f"{n}_{j}" in cols for n in _core.COMPLIANCE_OUTPUTS for j in ("rho", "phi"))


def test_a_rigid_joint_is_its_rotor_and_transmits_what_drives_it_less_its_inertia() -> None:
    """Mixed: rho compliant, phi and psi rigid with the same rotor inertia and friction; a
    rigid joint's rotor is its link and its transmitted torque tau - friction - J q''."""
    pid = control.JointPID(kp=0.4, kd=0.02, reference=(0.2, 1.0, 0.0))
    ms = [control.Motor(armature=J, stiffness=5.0, viscous=1e-3),
          control.Motor(armature=J, viscous=1e-3), control.Motor(armature=J, viscous=1e-3)]
    res = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=ms, controller=pid, t_eval=TE)
    c = res.control
    assert c is not None and c.rotor_angle is not None and c.spring_torque is not None
    np.testing.assert_array_equal(c.rotor_angle[:, 1:], res.q[:, 1:])
    assert c.rotor_rate is not None
    np.testing.assert_array_equal(c.rotor_rate[:, 1:], res.qd[:, 1:])
    want = c.tau[:, 1:] - c.friction[:, 1:] - J * res.qdd[:, 1:]
    np.testing.assert_allclose(c.spring_torque[:, 1:], want, rtol=1e-13, atol=1e-15)
    # The compliant motor's friction opposes its rotor's rate.
    np.testing.assert_allclose(c.friction[:, 0], 1e-3 * c.rotor_rate[:, 0], rtol=1e-14)


def test_a_stiff_joint_approaches_the_rigid_one() -> None:
    """As K grows the rotor follows the link and the run tends to the rigid joint's with the
    same rotor inertia on M (the difference falls as 1/K)."""
    pid = control.JointPID(kp=0.3, kd=0.01, reference=(0.0, 1.0, 0.0))
    kw = dict(t_eval=TE, controller=pid, rtol=1e-10, atol=1e-12)
    rigid = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=control.Motor(armature=J), **kw)
    gaps = []
    for k in (2e2, 2e3):
        soft = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=control.Motor(armature=J, stiffness=k,
                          stiffness_damping=0.05), **kw)  # fmt: skip
        gaps.append(float(np.max(np.abs(soft.q - rigid.q))))
    assert gaps[1] < 0.3 * gaps[0] and gaps[1] < 1e-3, gaps


def test_rigid_motors_give_todays_numbers_bit_for_bit_and_no_rotor_outputs() -> None:
    """stiffness=None is today's rigid joint: the same bits whatever its encoder reads (the
    rotor is the link), and no rotor outputs."""
    ctl = control.AttitudeController(kp=2.0, kd=0.05, ki=1.0, rate=500.0)
    runs = [g.simulate(P, Q0, QD0, (0.0, 0.2), t_eval=TE[:5], controller=ctl,
                       motors=control.Motor(armature=J, viscous=1e-3, encoder=e))
            for e in ("link", "rotor")]  # fmt: skip
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].control.tau, runs[1].control.tau)  # type: ignore[union-attr]
    assert runs[0].rotor_angle is None and runs[0].spring_torque is None
    assert not any(n.startswith("rotor_") for n in runs[0].table())


@pytest.mark.parametrize("rate", [None, 400.0])
def test_the_encoder_reads_the_rotor_or_the_link(rate: float | None) -> None:
    """A joint PID with an integrator holds what its encoder reads at the reference: phi's
    link (encoder="link"), or its rotor (encoder="rotor"), the link then sagging until its
    spring carries the joint's gravity load, K (theta - q) = -f_phi(q) (rho and psi rigid)."""
    ref = (0.0, 1.3, 0.0)
    pid = control.JointPID(kp=0.5, ki=2.0, kd=0.03, reference=ref, rate=rate)
    k, big = 4.0, 10 * J  # a rotor heavy enough for kd at 400 Hz
    out = {}
    for enc in ("link", "rotor"):
        ms = [control.Motor(armature=big),
              control.Motor(armature=big, stiffness=k, stiffness_damping=0.01, encoder=enc),
              control.Motor(armature=big)]  # fmt: skip
        r = g.simulate(P, [0.0, 1.3, 0.0], [0.0, 0.0, 0.0], (0.0, 6.0), motors=ms,
                       controller=pid, t_eval=[6.0], rtol=1e-9, atol=1e-11)  # fmt: skip
        assert r.status == 0 and r.rotor_angle is not None
        out[enc] = (r.q[-1], r.rotor_angle[-1])
    q_link, th_link = out["link"]
    assert abs(q_link[1] - ref[1]) < 2e-4 and abs(th_link[1] - ref[1]) > 0.04
    q_rot, th_rot = out["rotor"]
    assert abs(th_rot[1] - ref[1]) < 2e-4
    grav = -g.forcing(P, q_rot, [0.0, 0.0, 0.0])[1]
    np.testing.assert_allclose(k * (th_rot[1] - q_rot[1]), grav, rtol=2e-3)
    assert ref[1] - q_rot[1] > 0.04  # the sag, about the load over K


def test_compliant_runs_take_events_joint_stops_and_dense_output() -> None:
    """The rotors ride in the ODE's state: a stop's impact reverses the link's rate, not the
    rotor's (a spring passes no impulse), and the run goes on."""
    stop = ev.JointStop("phi", lower=0.9, upper=1.25, restitution=0.8)
    res = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=_springs(), t_eval=TE, dense_output=True,
                     joint_stops=stop, events=ev.coordinate("psi", 0.25), method="DOP853")
    assert res.status == 0 and res.impacts and res.t_events and res.t_events[0].size
    assert res.sol is not None
    np.testing.assert_allclose(res.sol(TE[-1])[:3], res.q[-1], rtol=1e-12, atol=1e-12)
    t_hit = res.impacts[0].t
    around = g.simulate(P, Q0, QD0, (0.0, 0.4), motors=_springs(), method="DOP853",
                        t_eval=[t_hit - 1e-7, t_hit + 1e-7], joint_stops=stop)  # fmt: skip
    assert around.rotor_rate is not None
    (a, b), (ra, rb) = around.qd[:, 1], around.rotor_rate[:, 1]
    assert a * b < 0 and abs(b) > 0.5 * abs(a)  # the link bounced
    assert abs(rb - ra) < 1e-4 * max(abs(ra), 1.0)  # its rotor did not


# -- Monte Carlo ---------------------------------------------------------------------------------

DEG = math.pi / 180.0
HAND = g.PrescribedBase(
    yaw=g.profiles.sine(3.0 * DEG, 7.0), pitch=g.profiles.sine(2.0 * DEG, 9.0),
    roll=g.profiles.sine(1.0 * DEG, 13.0), px=g.profiles.sine(0.004, 5.0),
)  # fmt: skip
SOFT = control.Motor(torque_limit=0.3, armature=2e-5, viscous=1e-3, stiffness=20.0,
                     stiffness_damping=2e-3, encoder="rotor", kt=0.1, resistance=4.0)
ATT = control.AttitudeController(kp=2.0, kd=0.05, target="follow", rate=1000.0)


def test_a_compliant_batch_sample_is_the_run_simulate_makes() -> None:
    """run_batch on a prescribed hand with compliant motors and an attitude controller: each
    sample's trajectory, counts and power are simulate's, bit for bit."""
    from gimbal_rs import montecarlo as mc

    q0 = np.array([[0.0, 0.5 * math.pi + 0.01 * i, 0.0] for i in range(3)])
    te = np.linspace(0.0, 0.2, 41)
    b = mc.run_batch(P, q0, base=HAND, motors=SOFT, controller=ATT, t_end=0.2, t_eval=te,
                     trajectories=True)  # fmt: skip
    assert b.trajectories is not None
    for i in range(3):
        r = g.simulate(P, q0[i], np.zeros(3), (0.0, 0.2), base=HAND, motors=SOFT, controller=ATT,
                       t_eval=te)  # fmt: skip
        assert b["status"][i] == r.status == 0
        assert (b["nfev"][i], b["n_accepted"][i]) == (r.nfev, r.n_accepted)
        rows = b.trajectories[i]
        assert np.array_equal(rows[:, :6], np.hstack([r.q, r.qd]))
        assert r.rotor_angle is not None and np.max(np.abs(r.rotor_angle - r.q)) > 1e-6


def test_vary_draws_the_stiffness_and_its_damping() -> None:
    vary = {"motors.stiffness": g.montecarlo.uniform(10.0, 30.0),
            "motors.psi.stiffness": g.montecarlo.uniform(40.0, 50.0),
            "motors.stiffness_damping": g.montecarlo.uniform(1e-3, 3e-3)}  # fmt: skip
    a = g.monte_carlo(P, 3, vary=vary, motors=SOFT, controller=ATT, t_end=0.05, seed=2)
    assert a.ok.all()
    k, c = a["param.motors.stiffness"], a["param.motors.stiffness_damping"]
    assert ((10.0 <= k) & (k <= 30.0)).all() and len(set(k)) == 3
    assert ((1e-3 <= c) & (c <= 3e-3)).all()
    kpsi = a["param.motors.psi.stiffness"]
    assert ((40.0 <= kpsi) & (kpsi <= 50.0)).all()
    rigid = control.Motor(armature=2e-5)
    with pytest.raises(InvalidParameterError, match="motor is rigid"):
        g.monte_carlo(P, 2, vary={"motors.stiffness": g.montecarlo.uniform(1.0, 2.0)},
                      motors=rigid, controller=ATT, t_end=0.05)  # fmt: skip


# -- linearize and natural_frequencies -----------------------------------------------------------

BAL = dataclasses.replace(g.GimbalParams.balanced(), damping=(0.0, 0.0, 0.0))


def test_a_compliant_joint_gives_the_two_inertia_resonance_and_antiresonance() -> None:
    """psi at phi = pi/2 on the balanced gimbal (the camera's centre of mass on psi's axis,
    its inertia diagonal) is decoupled from rho and phi, a link of inertia J_L = M[2, 2]; with
    a compliant motor of rotor inertia J_M and stiffness K it is the two-inertia system: a
    resonance at sqrt(K (J_L + J_M) / (J_L J_M)) (the eigenvalues of A) and an antiresonance
    at sqrt(K / J_L) (the zeros from the motor torque to the rotor angle: the links' motion
    with the rotors held, A's links block)."""
    jm, k = 3e-4, 15.0
    ms = [None, None, control.Motor(armature=jm, stiffness=k)]
    q = [0.0, 0.5 * math.pi, 0.0]
    a, b = D.linearize(BAL, q, motors=ms)
    assert a.shape == (12, 12) and b.shape == (12, 3)
    jl = g.Model(BAL, motors=ms).mass_matrix(q)[2, 2]
    np.testing.assert_allclose(jl, g.mass_matrix(BAL, q)[2, 2], rtol=1e-15)  # no J_M in M
    res = math.sqrt(k * (jl + jm) / (jl * jm))
    anti = math.sqrt(k / jl)
    lam = np.linalg.eigvals(a)
    assert np.min(np.abs(np.abs(lam) - res)) < 1e-9 * res
    zeros = np.linalg.eigvals(a[:6, :6])
    assert np.min(np.abs(np.abs(zeros) - anti)) < 1e-9 * anti
    # B: the motors' torque enters at the rotor, 1 / J_M; no other row of psi's.
    np.testing.assert_allclose(b[9 + 2, 2], 1.0 / jm, rtol=1e-14)
    assert b[3 + 2, 2] == 0.0
    modes = D.natural_frequencies(BAL, q=q, motors=ms)
    assert np.min(np.abs(modes.frequency - res / (2 * math.pi))) < 1e-9 * res


def test_three_compliant_joints_match_the_generalised_eigenproblem() -> None:
    """The full 3-joint case, undamped, about a rest pose of the nose-heavy gimbal: the modes of
    [[M, 0], [0, J]] x'' + [[G + K, -K], [-K, K]] x = 0 (x = (q, theta), M from mass_matrix, G
    the gravity stiffness -df/dq by central differences of forcing, K and J diagonal), built
    here independently of the core's linearisation."""
    p = dataclasses.replace(P, damping=(0.0, 0.0, 0.0))
    ks, jms = np.array([6.0, 9.0, 4.0]), np.array([2e-4, 1e-4, 5e-5])
    ms = [control.Motor(armature=float(j), stiffness=float(x))
          for j, x in zip(jms, ks, strict=True)]
    modes = D.natural_frequencies(p, motors=ms, guess=(0.0, 0.2, -1.0))
    q = modes.q
    m = g.mass_matrix(p, q)
    h = 1e-6
    gk = np.empty((3, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        z = np.zeros(3)
        gk[:, j] = -(g.forcing(p, q + dq, z) - g.forcing(p, q - dq, z)) / (2 * h)
    big_m = np.block([[m, np.zeros((3, 3))], [np.zeros((3, 3)), np.diag(jms)]])
    kk = np.diag(ks)
    big_k = np.block([[gk + kk, -kk], [-kk, kk]])
    w2 = np.linalg.eigvals(np.linalg.solve(big_m, big_k)).real
    want = np.sort(np.sqrt(w2[w2 > 1e-6 * w2.max()])) / (2 * math.pi)
    assert modes.A.shape == (12, 12)
    np.testing.assert_allclose(np.sort(modes.frequency), want, rtol=1e-6)
    assert len(modes.frequency) == 5  # rho on a level base has no restoring stiffness


def test_rigid_motors_linearise_as_before() -> None:
    q = [0.2, 1.3, -0.4]
    rigid = control.Motor(armature=J, viscous=1e-3)
    a, b = D.linearize(P, q, [0.3, -0.2, 0.5], motors=rigid)
    assert a.shape == (6, 6) and b.shape == (6, 3)
    m = g.Model(P, motors=rigid).mass_matrix(q)
    np.testing.assert_allclose(b[3:], np.linalg.inv(m), rtol=1e-10)


# -- the loop analysis ---------------------------------------------------------------------------


def _without_rigid_rotors(a: np.ndarray, b: np.ndarray, compliant: list[int]) -> tuple:
    """linearize's (q, qd, theta, theta_dot) with the rigid joints' rotor pairs (copies of
    their links, read by nothing) taken out: the plant analyze closes the loop around."""
    keep = list(range(6)) + [6 + j for j in compliant] + [9 + j for j in compliant]
    return a[np.ix_(keep, keep)], b[keep]


@pytest.mark.parametrize("encoder", ["link", "rotor"])
def test_analyze_closes_the_loop_around_linearizes_compliant_plant(encoder: str) -> None:
    """The analysis's open-loop plant is linearize's with the rotors of the compliant joints
    (rho and psi here; phi rigid), at a rest pose of the nose-heavy gimbal (where linearize's
    rotors at their links, the springs unloaded, are the equilibrium the loop rests in)."""
    ms = [control.Motor(armature=3e-4, stiffness=8.0, stiffness_damping=0.004, viscous=2e-3,
                        encoder=encoder),
          control.Motor(armature=2e-4, viscous=1e-3),
          control.Motor(armature=1e-4, stiffness=5.0, viscous=1e-3, coulomb=1e-3,
                        encoder=encoder)]  # fmt: skip
    q = D.natural_frequencies(P, guess=(0.2, 0.3, -1.0)).q
    assert np.max(np.abs(g.forcing(P, q, [0.0, 0.0, 0.0]))) < 1e-12
    pid = control.JointPID(kp=0.4, kd=0.02, reference=tuple(q))
    lp = control.analyze(P, ms, pid, q)
    a, b = D.linearize(P, q, motors=ms)
    want_a, want_b = _without_rigid_rotors(a, b, [0, 2])
    assert lp.A.shape == (10, 10)
    np.testing.assert_allclose(lp.A, want_a, rtol=1e-9, atol=1e-9 * np.max(np.abs(want_a)))
    np.testing.assert_allclose(lp.B, want_b, rtol=1e-9, atol=1e-12)


def _psi_poles(jl: float, jm: float, k: float, kp: float, kd: float, encoder: str) -> np.ndarray:
    """The closed loop of a PD on psi's encoder, psi the two-inertia system (link J_L, rotor
    J_M, spring K, no damping): J_M theta'' = u - K (theta - q), J_L q'' = K (theta - q)."""
    if encoder == "rotor":  # collocated: u = -(kp + kd s) theta
        c = [jl * jm, jl * kd, jm * k + (kp + k) * jl, kd * k, kp * k]
    else:  # non-collocated: u = -(kp + kd s) q
        c = [jl * jm, 0.0, k * (jl + jm), kd * k, kp * k]
    return np.roots(c)


@pytest.mark.parametrize("rate", [None, 2000.0])
def test_a_collocated_pd_is_stable_and_a_link_side_one_is_not_as_theory_and_simulate_say(
        rate: float | None) -> None:
    """psi of the balanced gimbal at phi = pi/2 is a two-inertia system. A PD on its rotor's
    encoder (collocated) has the closed-form poles of the quartic, all stable; the same PD on
    the link's encoder, with an undamped spring, has no s^3 term, so some pole is unstable.
    analyze says so (its poles the quartic's, continuous; sampled fast, the same verdict), and
    simulate agrees: a small offset of psi decays, or grows."""
    jm, k, kp, kd = 2e-4, 6.0, 0.05, 4e-3
    q = np.array([0.0, 0.5 * math.pi, 0.0])
    jl = g.mass_matrix(BAL, q)[2, 2]
    rigid = control.Motor(armature=1e-4)
    verdict = {}
    for enc in ("rotor", "link"):
        ms = [rigid, rigid, control.Motor(armature=jm, stiffness=k, encoder=enc)]
        pid = control.JointPID(kp=kp, kd=kd, reference=tuple(q), rate=rate,
                               feedforward="gravity")  # phi at 90 deg holds arm 2
        lp = control.analyze(BAL, ms, pid, q)
        if rate is None:
            want = _psi_poles(jl, jm, k, kp, kd, enc)
            for s in want:
                assert np.min(np.abs(lp.poles - s)) < 1e-7 * abs(s), (enc, s, lp.poles)
        assert lp.stable == (enc == "rotor")
        # A small offset of psi; the spring's deflection (the resonance) early and late.
        te = np.concatenate([np.linspace(0.0, 0.5, 201), np.linspace(5.5, 6.0, 201)])
        r = g.simulate(BAL, q + [0.0, 0.0, 1e-3], [0.0, 0.0, 0.0], (0.0, 6.0), motors=ms,
                       controller=pid, t_eval=te, rtol=1e-10, atol=1e-13)  # fmt: skip
        assert r.status == 0 and r.rotor_angle is not None
        sway = np.abs(r.rotor_angle[:, 2] - r.q[:, 2])
        verdict[enc] = np.max(sway[201:]) / np.max(sway[:201])
    assert verdict["rotor"] < 1e-2 and verdict["link"] > 10.0, verdict


def test_the_isolation_of_an_attitude_loop_on_compliant_joints_matches_a_sine_dwell() -> None:
    """The camera's rotation per handle rotation at 9 Hz through the springs (the IMU on the
    camera, each motor on its rotor: a loop the springs put between sensor and actuator),
    against simulate's sine-dwell of the handle about each world axis."""
    params, pose = g.GimbalParams.balanced(), [0.0, 0.5 * math.pi, 0.0]
    soft = control.Motor(armature=1e-3, viscous=1e-3, stiffness=100.0, stiffness_damping=2e-2,
                         encoder="rotor")  # fmt: skip
    ctl = control.AttitudeController(kp=2.0, kd=0.05, ki=1.0, target="hold", rate=1000.0,
                                     feedforward="gravity")  # fmt: skip
    la = control.analyze(params, soft, ctl, pose)
    assert la.stable and la.A.shape == (12, 12)
    iso = la.isolation(9.0)[0]
    for axis in range(3):
        base = g.PrescribedBase(**{("roll", "pitch", "yaw")[axis]: g.profiles.sine(1e-3, 9.0)})
        t1 = 3.0 + 8 / 9.0
        te = np.concatenate([[0.0], np.linspace(3.0, t1, 321)])
        r = g.simulate(params, pose, [0, 0, 0], (0.0, t1), base=base, t_eval=te,
                       motors=soft, controller=ctl, rtol=1e-9, atol=1e-12)  # fmt: skip
        assert r.success
        rel = r.R_C[1:] @ r.R_C[0].T  # the camera's small rotation from its start (world)
        th = 0.5 * np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                             rel[:, 1, 0] - rel[:, 0, 1]], axis=1)  # fmt: skip
        x = np.column_stack([np.sin(2 * np.pi * 9.0 * te[1:]), np.cos(2 * np.pi * 9.0 * te[1:]),
                             np.ones(len(te) - 1)])  # fmt: skip
        co, *_ = np.linalg.lstsq(x, th, rcond=None)
        h = (co[0] + 1j * co[1]) / 1e-3
        assert np.max(np.abs(h - iso[:, axis])) < 5e-4, (axis, h, iso[:, axis])


@pytest.mark.parametrize(("kd", "k"), [(0.02, 5.0), (0.02, 50.0), (0.02, 5000.0), (0.05, 5.0),
                                       (0.05, 5000.0), (0.2, 50.0)])  # fmt: skip
def test_the_rate_warning_samples_the_rotor_behind_its_spring(kd: float, k: float) -> None:
    """A PD on psi's rotor encoder at 1 kHz: at high frequency its D term sees the rotor alone
    (2e-5 kg m^2, not the rotor and the camera's 1.3e-3 of the rigid joint), so the sampled
    loop can be unstable where the rigid one is not. The warning fires exactly where analyze's
    sampled loop is unstable."""
    import warnings

    from gimbal_rs.errors import ControlRateWarning

    q = np.array([0.0, 0.5 * math.pi, 0.0])
    rigid = control.Motor(armature=1e-4)
    ms = [rigid, rigid, control.Motor(armature=J, stiffness=k, encoder="rotor")]
    pid = control.JointPID(kp=(0.0, 0.0, 1.0), kd=(0.0, 0.0, kd), reference=tuple(q),
                           rate=1000.0, feedforward="gravity")  # fmt: skip
    stable = control.analyze(BAL, ms, pid, q).stable
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        g.simulate(BAL, q, [0.0, 0.0, 0.0], (0.0, 0.01), motors=ms, controller=pid)
    warned = [x for x in w if issubclass(x.category, ControlRateWarning)]
    assert bool(warned) == (not stable), [str(x.message) for x in w]
    if warned:
        assert "too low for its gains" in str(warned[0].message)


def test_the_rate_warning_leaves_a_loop_unstable_across_its_spring_to_analyze() -> None:
    """The same PD on the link's encoder across an undamped spring is unstable run
    continuously: no rate fixes it, so the rate warning does not claim one would."""
    import warnings

    from gimbal_rs.errors import ControlRateWarning

    q = np.array([0.0, 0.5 * math.pi, 0.0])
    rigid = control.Motor(armature=1e-4)
    ms = [rigid, rigid, control.Motor(armature=2e-4, stiffness=6.0, encoder="link")]
    pid = control.JointPID(kp=0.05, kd=4e-3, reference=tuple(q), rate=2000.0,
                           feedforward="gravity")  # fmt: skip
    assert not control.analyze(BAL, ms, pid, q).stable
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        g.simulate(BAL, q, [0.0, 0.0, 0.0], (0.0, 0.01), motors=ms, controller=pid)
    assert not any(issubclass(x.category, ControlRateWarning) for x in w)
