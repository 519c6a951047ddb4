"""Issue 23: a Monte Carlo sample can have what a simulate run has. Events (a terminal one ends
the sample with status 1 and a ``t_event`` column), joint stops with restitution (columns
``n_impacts`` and ``energy_lost``) and continuous controllers with integral action or follow
mode run in simulate's own driver, so that each sample is simulate's run, bit for bit (the
Rust test ``lanes_isa.rs`` checks it on every instruction set)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, events
from gimbal_rs import montecarlo as mc
from gimbal_rs.errors import InvalidParameterError

P = g.GimbalParams.balanced()
DEG = math.pi / 180.0
HAND = g.PrescribedBase(
    yaw=g.profiles.sine(3.0 * DEG, 7.0), pitch=g.profiles.sine(2.0 * DEG, 9.0),
    roll=g.profiles.sine(1.0 * DEG, 13.0), px=g.profiles.sine(0.004, 5.0),
)  # fmt: skip
MOTOR = control.Motor(torque_limit=0.3, armature=2e-6, viscous=1e-3)
SAMPLED = control.AttitudeController(kp=20.0, kd=0.5, target="follow", rate=1000.0)
CONTINUOUS = control.AttitudeController(kp=20.0, ki=2.0, kd=0.5, target="follow", rate=None)
Q0 = np.array([[0.0, 0.5 * math.pi + 0.01 * i, 0.0] for i in range(3)])
TE = np.linspace(0.0, 0.3, 61)
COLS = ("rho", "phi", "psi", "rho_dot", "phi_dot", "psi_dot")


def _both(**kw):
    """A batch of Q0 on the hand with the motors, and simulate's run of each row."""
    b = mc.run_batch(P, Q0, base=HAND, motors=MOTOR, t_end=0.3, t_eval=TE, trajectories=True,
                     **kw)  # fmt: skip
    runs = [g.simulate(P, q, np.zeros(3), (0.0, 0.3), base=HAND, motors=MOTOR, t_eval=TE, **kw)
            for q in Q0]  # fmt: skip
    return b, runs


def _same(b: mc.MonteCarloResult, runs: list[g.SimulationResult]) -> None:
    assert b.trajectories is not None
    for i, r in enumerate(runs):
        assert b["status"][i] == r.status, (i, b["message"][i], r.message)
        assert b["message"][i] == r.message
        assert (b["nfev"][i], b["n_accepted"][i], b["n_rejected"][i]) == (
            r.nfev, r.n_accepted, r.n_rejected)
        # Where the run ended: its last output, its event or where it failed.
        end = r.t_failed if r.status < 0 else (r.t_events[0][0] if r.status == 1 else r.t[-1])
        assert b["t_final"][i] == end, i
        rows = b.trajectories[i]
        m = len(r.t)
        got = rows[:m, : len(COLS)]
        want = np.hstack([r.q, r.qd])
        assert np.array_equal(got, want), i  # bit for bit
        assert np.isnan(rows[m:]).all()


def test_a_terminal_event_ends_a_sample_as_it_ends_simulate():
    ev = events.coordinate("rho", 0.004, terminal=True)
    b, runs = _both(controller=SAMPLED, events=[ev])
    _same(b, runs)
    assert "t_event" in b.columns and "n_impacts" not in b.columns
    for i, r in enumerate(runs):
        assert r.t_events is not None
        first = r.t_events[0][0] if r.t_events[0].size else math.nan
        assert np.array_equal(b["t_event"][i], first, equal_nan=True)
        if r.status == 1:
            assert b["t_final"][i] == first
    assert (b["status"] == mc.STATUS["event"]).any()
    # Ended by its event, a sample succeeded: its statistics count.
    assert b.ok.all() and np.isfinite(b["camera_rotation_max"]).all()
    assert b.percentiles("camera_rotation_max").shape == (3,)


def test_joint_stops_with_restitution_in_a_batch_are_simulates_impacts():
    stop = events.JointStop("rho", -0.01, 0.01, restitution=0.7)
    b, runs = _both(joint_stops=[stop])
    _same(b, runs)
    assert (b["n_impacts"] > 0).any()
    for i, r in enumerate(runs):
        assert b["n_impacts"][i] == len(r.impacts)
        assert b["energy_lost"][i] == r.energy_lost
    # On a moving handle the impact changes the kinetic energy by either sign (the hand works).
    assert (b["energy_lost"] != 0).any()


def test_a_continuous_follow_law_with_integral_action_runs_in_a_batch():
    b, runs = _both(controller=CONTINUOUS)
    _same(b, runs)
    assert b.ok.all()
    # And in a hand-shake study: refused before, it now runs, the same as its scalar engine.
    kw = dict(motors=MOTOR, controller=CONTINUOUS, t_end=0.2, initial=mc.Initial(
        mode="given", q=[0.0, 0.5 * math.pi, 0.0]))  # fmt: skip
    lanes = mc.monte_carlo(P, 4, **kw)
    one = mc.monte_carlo(P, 4, engine="scalar", **kw)
    assert lanes.ok.all()
    for c in lanes.columns:
        same = (list(lanes[c]) == list(one[c]) if lanes[c].dtype == object
                else np.array_equal(lanes[c], one[c], equal_nan=True))  # fmt: skip
        assert same, c


def test_a_study_with_events_and_stops_in_chunks_keeps_every_column():
    kw = dict(t_end=0.3, events=[events.camera_deviation(0.5 * DEG)],
              joint_stops=[events.JointStop("psi", -0.01, 0.01)])  # fmt: skip
    whole = mc.monte_carlo(P, 6, **kw)
    parts = mc.monte_carlo(P, 6, chunk_size=4, **kw)
    for c in ("t_event", "n_impacts", "energy_lost"):
        assert np.array_equal(whole[c], parts[c], equal_nan=True), c
    assert whole.meta["events"] and whole.meta["joint_stops"]


def test_an_event_no_sample_can_have_is_refused_before_any_runs():
    # The same rule as each run's (the core builds the events on a model of the batch).
    stop = events.JointStop("psi", -0.5, 0.5)
    for kw, match in ((dict(events=[events.coordinate("x", 0.1)]), "event coordinate = 3"),
                      (dict(events=[events.joint_stop(2)], joint_stops=[stop]),
                       "joint stop event = 2: this run has 1 joint stops")):  # fmt: skip
        with pytest.raises(InvalidParameterError, match=match):
            mc.monte_carlo(P, 3, t_end=0.1, **kw)
        with pytest.raises(InvalidParameterError, match=match):
            mc.run_batch(P, Q0, t_end=0.1, **kw)
    # On a force-driven base the slide x is a coordinate: the same event is taken there.
    b = mc.run_batch(P, np.zeros((2, 4)), base=g.ForceDrivenBase(), t_end=0.1,
                     events=[events.coordinate("x", 0.1)])  # fmt: skip
    assert b.ok.all() and "t_event" in b.columns


def test_a_python_event_function_is_refused_with_the_built_ins_named():
    with pytest.raises(InvalidParameterError, match="built-in events of gimbal_rs.events"):
        mc.monte_carlo(P, 2, t_end=0.1, events=[lambda t, y: y[0]])
    with pytest.raises(InvalidParameterError, match="joint_stops"):
        mc.run_batch(P, Q0, t_end=0.1, joint_stops=["rho"])


STUDY = """
seed = 3
n = 4
[time]
t_end = 0.3
[[joint_stops]]
joint = "psi"
lower = -0.01
upper = 0.01
restitution = 0.5
[[events]]
kind = "camera_deviation"
value = 0.004
terminal = true
[[design]]
label = "balanced"
params = {preset = "balanced"}
"""


def test_a_study_file_takes_joint_stops_and_events():
    from gimbal_rs import montecarlo_cli
    from gimbal_rs.studies.schema import ScenarioError

    cfg = montecarlo_cli.loads(STUDY, "stops.toml")
    assert cfg.options["joint_stops"] == [events.JointStop("psi", -0.01, 0.01, restitution=0.5)]
    assert cfg.options["events"] == [events.camera_deviation(0.004, terminal=True)]
    d = cfg.designs[0]
    r = mc.monte_carlo(d.params, cfg.n, seed=cfg.seed, disturbance=cfg.disturbance,
                       initial=cfg.initial, **cfg.options)  # fmt: skip
    assert {"t_event", "n_impacts", "energy_lost"} <= set(r.columns)
    want = mc.monte_carlo(d.params, 4, seed=3, t_end=0.3, joint_stops=cfg.options["joint_stops"],
                          events=cfg.options["events"])  # fmt: skip
    assert np.array_equal(r["t_event"], want["t_event"], equal_nan=True)
    # A bad table names the file and the key.
    for bad, key in ((STUDY.replace('kind = "camera_deviation"', 'kind = "pointing"'),
                      "events[0].kind: expected one of"),
                     (STUDY.replace("restitution = 0.5", "restitution = 2.0"),
                      "joint_stops[0]: JointStop.restitution"),
                     (STUDY.replace("value = 0.004\n", ""), "events[0].value: missing"),
                     (STUDY.replace("upper = 0.01\n", "upper = 0.01\nspeed = 1\n"),
                      "joint_stops[0].speed: unknown key")):  # fmt: skip
        with pytest.raises(ScenarioError, match=re.escape(f"stops.toml: {key}")):
            montecarlo_cli.loads(bad, "stops.toml")
