"""Issue 23: ``gimbal_rs.Model``, the compiled model handle. It holds a validated (params, base,
torques, motors, controller) built once in the core; its methods give what the plain functions
give, bit for bit (the plain functions build one and call it), and refuse bad input with the
same typed exceptions."""

from __future__ import annotations

import copy
import math
import pickle
import threading

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, events, profiles
from gimbal_rs.errors import (
    GimbalError,
    IntegrationError,
    InvalidParameterError,
    SingularMassMatrixError,
)

DEG = math.pi / 180.0
P = g.GimbalParams.balanced()
HAND = g.PrescribedBase(yaw=profiles.sine(3.0 * DEG, 7.0), pitch=profiles.sine(2.0 * DEG, 9.0),
                        px=profiles.sine(0.004, 5.0))  # fmt: skip
MOTOR = control.Motor(torque_limit=0.3, armature=2e-6, viscous=1e-3)
CTRL = control.AttitudeController(kp=20.0, ki=2.0, kd=0.5, target="follow", rate=1000.0)
Q0 = np.array([0.05, 0.5 * math.pi + 0.02, -0.03])

# (model arguments, q0, qd0, t_span, run options): one of each kind of run.
CASES = {
    "fixed": ({"params": g.GimbalParams()}, [0.3, 0.5, 0.2], [0.0, 0.0, 0.0], (0.0, 1.0), {}),
    "fixed, tilted, DOP853, t_eval": (
        {"params": g.GimbalParams(), "base": g.FixedBase(theta=0.2)}, [0.3, 0.5, 0.2],
        [0.1, 0.0, -0.2], (0.0, 0.5),
        {"method": "DOP853", "t_eval": np.linspace(0.0, 0.5, 11), "rtol": 1e-9, "atol": 1e-11},
    ),
    "force-driven, torques": (
        {"params": g.GimbalParams(), "base": g.ForceDrivenBase(force=profiles.sine(2.0, 3.0)),
         "torques": [0.0, profiles.step(0.01, 0.1), 0.0]},
        [0.3, 0.5, 0.2, 0.0], [0.0, 0.0, 0.0, 0.0], (0.0, 0.4), {"dense_output": True},
    ),
    "hand, motors, controller": (
        {"params": P, "base": HAND, "motors": MOTOR, "controller": CTRL}, Q0, np.zeros(3),
        (0.0, 0.2), {"t_eval": np.linspace(0.0, 0.2, 21)},
    ),
    "hand, events, stops": (
        {"params": P, "base": HAND}, Q0, [0.0, 0.0, 4.0], (0.0, 0.5),
        {"events": [events.camera_deviation(0.05, terminal=True)],
         "joint_stops": [g.JointStop("psi", -0.1, 0.1, 0.8)]},
    ),
}  # fmt: skip


def _same(a: g.SimulationResult, b: g.SimulationResult) -> None:
    assert (a.status, a.message, a.nfev, a.n_accepted, a.n_rejected) == (
        b.status, b.message, b.nfev, b.n_accepted, b.n_rejected)  # fmt: skip
    for name in ("t", "q", "qd", "qdd", "E", "F_cam", "lock_index"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.impacts == b.impacts
    assert (a.t_events is None) == (b.t_events is None)
    if a.t_events is not None and b.t_events is not None:
        for x, y in zip(a.t_events, b.t_events, strict=True):
            assert np.array_equal(x, y)
    if a.control is not None:
        assert b.control is not None
        assert np.array_equal(a.control.tau, b.control.tau)
        assert np.array_equal(a.control.attitude_error, b.control.attitude_error)
    if a.sol is not None:
        assert b.sol is not None
        ts = np.linspace(a.t[0], a.t[-1], 7)
        assert np.array_equal(a.sol(ts), b.sol(ts))


@pytest.mark.parametrize("case", list(CASES))
def test_model_simulate_is_simulate_bit_for_bit(case: str) -> None:
    kw, q0, qd0, span, run = CASES[case]
    model = g.Model(**kw)
    plain = g.simulate(kw["params"], q0, qd0, span, **{k: v for k, v in kw.items()
                                                        if k != "params"}, **run)  # fmt: skip
    first = model.simulate(q0, qd0, span, **run)
    again = model.simulate(q0, qd0, span, **run)  # the model is not changed by a run
    _same(plain, first)
    _same(plain, again)
    assert model.n_coords == len(q0)
    assert model.params is kw["params"]


@pytest.mark.parametrize("case", ["fixed", "force-driven, torques", "hand, motors, controller"])
def test_model_mass_and_forcing_are_the_plain_functions(case: str) -> None:
    kw, q0, qd0, _, _ = CASES[case]
    model = g.Model(**kw)
    rng = np.random.default_rng(3)
    base, torques = kw.get("base"), kw.get("torques")
    for _ in range(5):
        q = np.asarray(q0) + rng.normal(0.0, 0.3, len(q0))
        qd = rng.normal(0.0, 1.0, len(q0))
        t = float(rng.uniform(0.0, 1.0))
        m, f = model.mass_and_forcing(q, qd, t=t)
        assert m.shape == (len(q), len(q)) and f.shape == (len(q),)
        assert np.array_equal(model.mass_matrix(q, t=t), m)
        assert np.array_equal(model.forcing(q, qd, t=t), f)
        if "motors" not in kw:  # the plain functions have no motors
            m0, f0 = g.mass_and_forcing(kw["params"], q, qd, t=t, base=base, torques=torques)
            assert np.array_equal(m, m0) and np.array_equal(f, f0)
            assert np.array_equal(g.mass_matrix(kw["params"], q, t=t, base=base), m)


def test_model_with_motors_adds_their_rotor_inertia() -> None:
    """The model's M is what its runs integrate: with motors, each rotor's armature on the
    diagonal (docs/MODEL.md, motors)."""
    bare, powered = g.Model(P, base=HAND), g.Model(P, base=HAND, motors=MOTOR)
    m0 = bare.mass_matrix(Q0, t=0.1)
    m1 = powered.mass_matrix(Q0, t=0.1)
    assert np.allclose(m1 - m0, MOTOR.armature * np.eye(3), rtol=0.0, atol=1e-18)


@pytest.mark.parametrize(
    "kw",
    [
        {"params": "balanced"},
        {"params": P, "base": "fixed"},
        {"params": P, "torques": [0.0, 1.0]},
        {"params": P, "torques": [0.0, "x", 0.0]},
        {"params": P, "motors": "strong"},
        {"params": P, "controller": 3.0},
        {"params": P, "motors": [MOTOR, MOTOR]},
        {"params": P, "motors": MOTOR, "controller": "pid"},
    ],
)
def test_a_bad_model_is_refused_where_it_is_made(kw: dict[str, object]) -> None:
    with pytest.raises(InvalidParameterError):
        g.Model(**kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "call",
    [
        lambda m: m.simulate([0.3, 0.5], [0, 0, 0], (0, 1)),
        lambda m: m.simulate([0.3, 0.5, math.nan], [0, 0, 0], (0, 1)),
        lambda m: m.simulate([0.3, 0.5, 0.2], [0, 0, 0], (0, math.inf)),
        lambda m: m.simulate([0.3, 0.5, 0.2], [0, 0, 0], (0, 1), rtol=-1.0),
        lambda m: m.simulate([0.3, 0.5, 0.2], [0, 0, 0], (0, 1), method="RK23"),
        lambda m: m.mass_and_forcing([0.3, 0.5, 0.2], [0, 0]),
        lambda m: m.mass_and_forcing(np.array([0.3, 0.5, 0.2, 0.1]), np.zeros(4)),
        lambda m: m.mass_and_forcing(np.array([0.3, 0.5, 0.2]), np.zeros(3), t=math.nan),
        lambda m: m.mass_matrix(np.array([0.3, 0.5, math.inf])),
        lambda m: m.mass_and_forcing(np.array([[0.3, 0.5, 0.2]]).T[:, 0], np.zeros(3), t="0"),
    ],
)
def test_bad_calls_on_a_model_raise_typed_errors(call) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidParameterError):
        call(g.Model(g.GimbalParams()))


def test_overflowing_states_and_singular_models_raise_typed_errors() -> None:
    model = g.Model(g.GimbalParams())
    with pytest.raises(IntegrationError):
        model.forcing(np.array([0.3, 0.5, 0.2]), np.array([1e200, 1e200, 1e200]))
    point = g.Model(g.GimbalParams(L2a=0.12, camera_offset=[0.0, 0.0, 0.10]))
    with pytest.raises(SingularMassMatrixError) as ei:
        point.simulate([0.3, 0.5, 0.2], [0, 0, 0], (0.0, 0.1))
    assert ei.value.coordinate == "psi"


def test_array_layouts_a_model_takes() -> None:
    """Strided views, integer arrays, lists and (k, 1) columns give the same numbers as a
    contiguous float64 vector."""
    model = g.Model(g.GimbalParams())
    q = np.array([0.3, 0.5, 0.2])
    m, f = model.mass_and_forcing(q, np.zeros(3))
    wide = np.zeros(6)
    wide[::2] = q
    for qq in (wide[::2], q.tolist(), q.reshape(3, 1), np.asfortranarray(q)):
        m1, f1 = model.mass_and_forcing(qq, [0, 0, 0])
        assert np.array_equal(m, m1) and np.array_equal(f, f1)
    r0 = model.simulate(q, np.zeros(3), (0.0, 0.2))
    r1 = model.simulate(wide[::2], np.zeros(3, dtype=np.int64), (0, 0.2))
    assert np.array_equal(r0.q, r1.q)


def test_a_model_pickles_and_copies_as_its_arguments() -> None:
    kw, q0, qd0, span, run = CASES["hand, motors, controller"]
    model = g.Model(**kw)
    want = model.simulate(q0, qd0, span, **run)
    for other in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model), copy.copy(model)):
        assert isinstance(other, g.Model)
        _same(want, other.simulate(q0, qd0, span, **run))
    assert "powered" in repr(model) and "PrescribedBase" in repr(model)


def test_a_python_controller_on_a_model_raises_its_own_error_each_run() -> None:
    """The callable's exception comes back from the run that raised it, and is not left over
    for the model's next run."""
    broken = {"now": True}

    def law(t: float, y: np.ndarray) -> list[float]:
        if broken["now"] and t > 0.02:
            raise RuntimeError("sensor unplugged")
        return [0.0, 0.0, -0.01 * float(y[5])]

    model = g.Model(P, motors=MOTOR, controller=control.CustomController(func=law, rate=500.0))
    for _ in range(2):
        with pytest.raises(RuntimeError, match="sensor unplugged"):
            model.simulate(Q0, np.zeros(3), (0.0, 0.1))
    broken["now"] = False
    r = model.simulate(Q0, np.zeros(3), (0.0, 0.1))
    assert r.success and r.t[-1] == 0.1


def test_one_model_from_two_threads_gives_each_its_own_run() -> None:
    model = g.Model(P, base=HAND, motors=MOTOR, controller=CTRL)
    starts = [Q0 + [0.0, 0.01 * i, 0.0] for i in range(6)]
    want = [model.simulate(q, np.zeros(3), (0.0, 0.2)) for q in starts]
    got: dict[int, g.SimulationResult] = {}
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            got[i] = model.simulate(starts[i], np.zeros(3), (0.0, 0.2))
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(starts))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for i, w in enumerate(want):
        _same(w, got[i])


def test_model_errors_are_gimbal_errors() -> None:
    with pytest.raises(GimbalError):
        g.Model(g.GimbalParams()).simulate([0.3, 0.5, 0.2], [0, 0, 0], (0.0, 1.0), max_steps=0)
