"""Motors and controllers end to end: the Python facade, the custom-controller slow path against
the built-in law (bit for bit), typed errors, zero gains against the unpowered run, and the
[motors] / [controller] sections of scenario files."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, profiles
from gimbal_rs.errors import GimbalError, InvalidParameterError
from gimbal_rs.studies import loader


def point_gimbal(k: float) -> g.GimbalParams:
    """Every mass where the axes meet, an isotropic camera inertia k: at phi = 90 deg rho obeys
    k rho'' = tau exactly (nothing couples it to phi and psi)."""
    return g.GimbalParams(
        L1a=0.0, L1b=0.0, L2a=0.0, L2b=0.0, camera_offset=[0.0, 0.0, 0.0],
        Ic=np.eye(3) * k, damping=[0.0, 0.0, 0.0],
    )  # fmt: skip


def test_continuous_pd_step_matches_the_closed_form() -> None:
    k, kp, kd, r = 0.004, 0.2, 0.01, 0.3
    pid = control.JointPID(kp=[kp, 0, 0], kd=[kd, 0, 0], reference=[r, 0.0, 0.0], rate=None)
    t = np.linspace(0.0, 1.0, 101)
    res = g.simulate(point_gimbal(k), [0.0, math.pi / 2, 0.0], [0, 0, 0], (0.0, 1.0), t_eval=t,
                     rtol=1e-11, atol=1e-13, motors=[control.Motor(), None, None],
                     controller=pid)  # fmt: skip
    wn = math.sqrt(kp / k)
    z = kd / (2 * math.sqrt(kp * k))
    wd = wn * math.sqrt(1 - z * z)
    exact = r * (1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z)
                                             * np.sin(wd * t)))  # fmt: skip
    np.testing.assert_allclose(res.q[:, 0], exact, atol=1e-8)
    assert res.control is not None
    np.testing.assert_allclose(res.control.tau[:, 0], kp * (r - res.q[:, 0]) - kd * res.qd[:, 0],
                               atol=1e-12)  # fmt: skip


def _hand() -> g.PrescribedBase:
    d = math.pi / 180
    s = profiles.sum_of_sines
    return g.PrescribedBase(
        roll=s([3 * d, 1 * d], [1.3, 3.1]), pitch=s([4 * d, 1.2 * d], [0.8, 2.9]),
        yaw=s([5 * d, 1.5 * d], [0.6, 2.3]), px=s([0.004], [1.1]),
    )  # fmt: skip


def test_a_python_controller_equals_the_built_in_law_bit_for_bit() -> None:
    kp, kd = (0.5, 0.8, 0.3), (0.02, 0.03, 0.01)
    ref = (0.1, 1.4, -0.2)
    calls = []

    def pd(t: float, y: np.ndarray) -> list[float]:
        calls.append(t)
        return [kp[i] * (ref[i] - y[i]) + 0.0 * 0.0 + kd[i] * (0.0 - y[3 + i]) for i in range(3)]

    kw = dict(base=_hand(), t_eval=np.linspace(0, 0.5, 51), motors=control.Motor(torque_limit=0.5))
    q0 = [0.0, 1.3, 0.0]
    built_in = g.simulate(g.GimbalParams.balanced(), q0, [0, 0, 0], (0.0, 0.5),
                          controller=control.JointPID(kp=kp, kd=kd, reference=ref, rate=500.0),
                          **kw)  # type: ignore[arg-type]  # fmt: skip
    custom = g.simulate(g.GimbalParams.balanced(), q0, [0, 0, 0], (0.0, 0.5),
                        controller=control.CustomController(func=pd, rate=500.0),
                        **kw)  # type: ignore[arg-type]  # fmt: skip
    assert len(calls) == 250  # t = 0, 0.002, ..., 0.498
    assert np.array_equal(built_in.q, custom.q)
    assert built_in.control is not None and custom.control is not None
    assert np.array_equal(built_in.control.tau, custom.control.tau)
    # A plain callable is a custom controller at 1 kHz.
    plain = g.simulate(g.GimbalParams.balanced(), q0, [0, 0, 0], (0.0, 0.01), controller=pd)
    assert plain.success


def test_an_exception_in_a_python_controller_propagates() -> None:
    class Boom(RuntimeError):
        pass

    def bad(t: float, y: np.ndarray) -> list[float]:
        if t > 0.05:
            raise Boom("the firmware crashed")
        return [0.0, 0.0, 0.0]

    with pytest.raises(Boom, match="firmware"):
        g.simulate(g.GimbalParams.balanced(), [0, 1.0, 0], [0, 0, 0], (0.0, 0.2), controller=bad)
    with pytest.raises(InvalidParameterError, match="three torques"):
        g.simulate(g.GimbalParams.balanced(), [0, 1.0, 0], [0, 0, 0], (0.0, 0.2),
                   controller=lambda t, y: [1.0])  # fmt: skip


def test_zero_motors_and_zero_gains_reproduce_the_unpowered_run_bit_for_bit() -> None:
    p = g.GimbalParams.balanced()
    torques = [profiles.sine(0.01, 2.0), 0.0, 0.002]
    kw = dict(base=_hand(), torques=torques)
    off = g.simulate(p, [0.1, 1.2, -0.2], [0, 0, 0], (0.0, 1.0), **kw)  # type: ignore[arg-type]
    assert off.control is None
    for rate in (1000.0, None):
        on = g.simulate(p, [0.1, 1.2, -0.2], [0, 0, 0], (0.0, 1.0), motors=control.Motor(),
                        controller=control.AttitudeController(rate=rate),
                        **kw)  # type: ignore[arg-type]  # fmt: skip
        assert np.array_equal(off.t, on.t) and np.array_equal(off.q, on.q)
        assert on.control is not None
        assert not on.control.saturated.any()


def test_attitude_follow_holds_the_camera_and_saturation_is_respected() -> None:
    p = g.GimbalParams.balanced()
    m = control.Motor(torque_limit=0.3, armature=2e-5, viscous=1e-3, coulomb=2e-3, kt=0.1,
                      resistance=5.0)  # fmt: skip
    c = control.AttitudeController(kp=20.0, kd=0.5, target="follow", follow_tau=0.5,
                                   feedforward="gravity")  # fmt: skip
    t = np.linspace(0, 2, 401)
    on = g.simulate(p, [0, math.pi / 2, 0], [0, 0, 0], (0, 2), base=_hand(), t_eval=t,
                    motors=m, controller=c)  # fmt: skip
    assert on.control is not None
    assert np.all(np.abs(on.control.tau) <= 0.3)
    np.testing.assert_array_equal(on.control.saturated, np.abs(on.control.tau_cmd) > 0.3)
    np.testing.assert_allclose(on.control.current, on.control.tau / 0.1)
    np.testing.assert_allclose(on.control.power, 5.0 * on.control.current**2
                               + on.control.tau * on.qd)  # fmt: skip
    assert float(np.degrees(np.sqrt(np.mean(on.control.attitude_error[100:] ** 2)))) < 1.5


def test_a_continuous_follow_and_integral_loop_is_the_limit_of_the_sampled_one() -> None:
    """Its integrators and follow heading are states of the ODE: the sampled loop at rising
    rates closes in on it, its record reads them, and events and the dense output see [q, q']."""
    p = g.GimbalParams.balanced()
    m = control.Motor(torque_limit=1.2)
    t = np.linspace(0, 1, 101)

    def run(rate: float | None, **kw: object) -> g.SimulationResult:
        c = control.AttitudeController(kp=20.0, ki=40.0, kd=0.5, target="follow",
                                       follow_tau=0.3, rate=rate)  # fmt: skip
        return g.simulate(p, [0, math.pi / 2, 0], [0, 0, 0], (0, 1), base=_hand(), t_eval=t,
                          motors=m, controller=c, rtol=1e-9, atol=1e-11, **kw)  # type: ignore[arg-type]  # fmt: skip

    seen: list[int] = []

    def rho_event(tt: float, y: np.ndarray) -> float:
        seen.append(len(y))
        return float(y[0]) - 0.01

    cont = run(None, dense_output=True, events=[rho_event])
    assert cont.success and cont.control is not None
    assert set(seen) == {6}
    assert cont.sol is not None and cont.sol(0.5).shape == (6,)
    np.testing.assert_allclose(cont.sol(t[50]), np.r_[cont.q[50], cont.qd[50]], atol=1e-9)
    assert cont.y_events is not None and all(y.shape[1:] == (6,) for y in cont.y_events)
    # The integrators and the follow heading moved (the heading with the handle's yaw).
    assert np.ptp(cont.control.integral, axis=0).max() > 1e-4
    assert np.ptp(cont.control.target_yaw) > 1e-3

    def gap(r: g.SimulationResult) -> float:
        assert r.control is not None and cont.control is not None
        return max(float(np.abs(r.q - cont.q).max()),
                   float(np.abs(r.control.target_yaw - cont.control.target_yaw).max()))  # fmt: skip

    g1, g4 = gap(run(1000.0)), gap(run(4000.0))
    assert g4 < 0.4 * g1 and g1 < 1e-3, (g1, g4)


@pytest.mark.filterwarnings("ignore::gimbal_rs.errors.GimbalLockWarning")  # starts at lock
def test_monte_carlo_runs_a_continuous_loop_with_states_as_simulate_does() -> None:
    # Refused before issue 23: the follow heading and the integrators are states of
    # simulate's ODE, and such samples now run in simulate's driver.
    c = control.AttitudeController(kp=20.0, kd=0.5, target="follow", rate=None)
    r = g.monte_carlo(g.GimbalParams.balanced(), 4, controller=c, motors=control.Motor(),
                      t_end=0.2, progress=False)  # fmt: skip
    assert r.ok.all() and not r.failed
    # A drawn ki gives a continuous PD law integrators of its own: it runs too.
    pd = control.AttitudeController(kp=20.0, kd=0.5, rate=None)
    d = g.monte_carlo(g.GimbalParams.balanced(), 4, controller=pd, motors=control.Motor(),
                      vary={"controller.ki": {"dist": "uniform", "low": 0.0, "high": 1.0}},
                      t_end=0.2, progress=False)  # fmt: skip
    assert d.ok.all() and np.ptp(d["param.controller.ki"]) > 0


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: control.Motor(torque_limit=0.0), "torque_limit"),
        (lambda: control.Motor(resistance=1.0), "kt"),
        (lambda: control.SensorNoise(gyro=-1.0), "gyro"),
        (lambda: control.JointPID(kp=[1.0, 2.0]), "three"),
        (lambda: control.AttitudeController(target="sideways"), "target"),
        (lambda: control.AttitudeController(target="point"), "direction"),
        (lambda: control.CustomController(func=print, rate=None), "rate"),
        (lambda: control.JointPID(feedforward="magic"), "feedforward"),
    ],
)
def test_bad_motors_and_controllers_are_typed_errors(make: object, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        make()  # type: ignore[operator]


def test_the_core_refuses_what_needs_a_sampled_controller() -> None:
    p = g.GimbalParams.balanced()
    with pytest.raises(InvalidParameterError, match="sampled"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (0, 0.1),
                   controller=control.AttitudeController(kp=1.0, delay=True,
                                                         rate=None))  # fmt: skip
    with pytest.raises(InvalidParameterError, match="motors"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (0, 0.1), motors=[control.Motor()])
    with pytest.raises(InvalidParameterError, match="controller"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (0, 0.1), controller=3)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="samples over t_span"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (0, 10.0),
                   controller=control.AttitudeController(kp=1.0, rate=1e6))  # fmt: skip
    with pytest.raises(InvalidParameterError, match="forward in time"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (1.0, 0.0),
                   controller=control.AttitudeController(kp=1.0))  # fmt: skip
    bad = control.AttitudeController(kp=1.0, orientation=2 * np.eye(3))
    with pytest.raises(GimbalError, match="rotation"):
        g.simulate(p, [0, 1, 0], [0, 0, 0], (0, 0.1), controller=bad)


SCENARIO = """
name = "motors"
title = "t"
angle_unit = "deg"
[params]
preset = "balanced"
[initial]
phi = 90.0
[time]
t_end = 0.2
n_out = 21
[motors]
torque_limit = 1.0
kt = 0.1
resistance = 4.0
[motors.psi]
torque_limit = 0.5
[controller]
kind = "attitude"
target = "follow"
kp = 10.0
kd = 0.3
rate = 500.0
noise = { gyro = 0.001, seed = 3 }
[[variant]]
label = "on"
[[variant]]
label = "off"
motors = { enabled = false }
controller = { kind = "none" }
"""


def test_scenario_files_configure_motors_and_controllers() -> None:
    sc = loader.loads(SCENARIO, source="motors.toml")
    on, off = sc.variants
    kw = on.simulate_kwargs()
    assert isinstance(kw["controller"], control.AttitudeController)
    assert kw["controller"].rate == 500.0 and kw["controller"].noise.seed == 3
    assert [m.torque_limit for m in kw["motors"]] == [1.0, 1.0, 0.5]
    assert "motors" not in off.simulate_kwargs()
    assert on.config["controller"]["target"] == "follow"
    res = g.simulate(on.params, on.q0, on.qd0, on.t_span, **kw)
    assert res.control is not None and res.control.tau.shape == (21, 3)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("kp = 10.0", "kp = 'ten'"), "controller.kp"),
        (("torque_limit = 0.5", "torque_limt = 0.5"), "did you mean 'torque_limit'"),
        (("rate = 500.0", "rate = -5.0"), "controller.rate"),
        (('target = "follow"', 'target = "follow"\nreference = { rho = 1.0 }'), "reference"),
        (("kd = 0.3", "kd = 0.3\nki = 1.0\nrate = 'continuous'"), "sampled"),
    ],
)
def test_bad_motor_and_controller_sections_name_the_key(edit: tuple[str, str], match: str) -> None:
    text = SCENARIO.replace(*edit, 1)
    if "continuous" in edit[1]:
        text = text.replace("rate = 500.0\n", "", 1)
    with pytest.raises(InvalidParameterError, match=match):
        loader.loads(text, source="motors.toml")
