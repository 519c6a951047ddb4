"""A run's table (table(), to_pandas(), to_csv()) and a study's data files hold every output the
run has: the states, every derived output and, with motors or a controller, every time series of
result.control (commanded and delivered torque, saturation, friction, current, power, attitude
error, integrators, follow heading)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control, summary

BAL = g.GimbalParams.balanced()
T_EVAL = np.linspace(0.0, 0.2, 21)
JOINTS = ("rho", "phi", "psi")
# Every derived output SimulationResult documents (its docstring's list), written out here as
# the test's own oracle.
DOCUMENTED = ("p1", "p2", "p3", "pc", "v1", "v2", "v3", "vc", "a1", "a2", "a3", "ac", "w_A",
              "w_B", "w_C", "R_H", "R_C", "d", "T", "V", "E", "F_cam", "F_C", "F_A2", "F_A1",
              "lock_index")  # fmt: skip
MOTOR = control.Motor(torque_limit=0.2, armature=1e-5, viscous=1e-3, coulomb=2e-3, kt=0.1,
                      resistance=5.0)  # fmt: skip


#: A compliant psi (issue 25): its rotor's angle, rate, spring torque and energies are series too.
SOFT = [MOTOR, MOTOR, dataclasses.replace(MOTOR, stiffness=30.0, stiffness_damping=1e-3)]


def _controllers():
    for rate in (1000.0, None):
        yield control.JointPID(kp=3.0, ki=0.5, kd=0.2, reference=[0.0, 1.05, 0.0], rate=rate)
        yield control.AttitudeController(kp=4.0, ki=0.2, kd=0.3, target="follow", rate=rate)


def _run(ctrl, motors=MOTOR):
    hand = g.PrescribedBase(pitch=g.profiles.sine(0.05, 3.0))
    return g.simulate(BAL, [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], (0.0, 0.2), t_eval=T_EVAL,
                      base=hand, motors=motors, controller=ctrl)  # fmt: skip


def _expected(r: g.SimulationResult) -> dict[str, np.ndarray]:
    """Each column the table must have, with its values, built from the attributes."""
    out: dict[str, np.ndarray] = {"t": r.t}
    for suffix, a in (("", r.q), ("_dot", r.qd), ("_ddot", r.qdd)):
        for i, c in enumerate(r.coordinates):
            out[c + suffix] = a[:, i]

    def put(name, a, axes):
        if a.ndim == 1:
            out[name] = a
        elif a.ndim == 2:
            out.update({f"{name}_{ax}": a[:, i] for i, ax in enumerate(axes)})
        else:
            out.update({f"{name}_{i}{j}": a[:, i, j] for i in range(3) for j in range(3)})

    for name in DOCUMENTED:
        put(name, getattr(r, name), "xyz")
    if r.control is not None:
        for f in dataclasses.fields(r.control):
            a = getattr(r.control, f.name)
            # A time series (torque_limit is the run's constant; a rigid run has no rotors).
            if a is not None and a.shape[:1] == r.t.shape:
                put(f.name, a, JOINTS)
    return out


@pytest.mark.parametrize("compliant", [False, True], ids=["rigid", "compliant"])
@pytest.mark.parametrize("ctrl", list(_controllers()), ids=lambda c: f"{type(c).__name__}-"
                         f"{'continuous' if c.rate is None else 'sampled'}")  # fmt: skip
def test_table_holds_every_control_and_derived_output(ctrl, compliant, tmp_path):
    r = _run(ctrl, SOFT if compliant else MOTOR)
    assert r.success and r.control is not None
    rotors = [n for n in ("rotor_angle_psi", "spring_torque_psi", "rotor_kinetic")
              if n in _expected(r)]
    assert len(rotors) == (3 if compliant else 0)
    assert r.control.saturated.any()  # the small limit bites: saturation is in the record
    want = _expected(r)
    for name in ("tau_cmd_phi", "tau_phi", "saturated_phi", "current_phi", "power_phi",
                 "attitude_error", "friction_rho", "integral_psi", "target_yaw"):  # fmt: skip
        assert name in want
    tab = r.table()
    assert set(want) <= set(tab), sorted(set(want) - set(tab))
    for name, a in want.items():
        np.testing.assert_array_equal(tab[name], a, err_msg=name)
    # Every time series of ControlResult is a column: none is left out by name.
    series = [f.name for f in dataclasses.fields(r.control) if f.name != "torque_limit"]
    assert series == list(control.ControlResult.SERIES)

    df = r.to_pandas()
    assert list(df.columns) == list(tab)
    np.testing.assert_array_equal(df["tau_phi"], r.control.tau[:, 1])
    assert df["saturated_phi"].dtype == bool

    path = tmp_path / "run.csv"
    r.to_csv(path)
    back = np.genfromtxt(path, delimiter=",", names=True)
    assert back.dtype.names == tuple(tab)
    np.testing.assert_array_equal(back["tau_cmd_phi"], r.control.tau_cmd[:, 1])
    np.testing.assert_array_equal(back["saturated_phi"], r.control.saturated[:, 1])
    np.testing.assert_array_equal(back["attitude_error"], r.control.attitude_error)


@pytest.mark.parametrize("compliant", [False, True], ids=["rigid", "compliant"])
def test_a_study_data_file_holds_every_output(compliant, tmp_path):
    r = _run(control.AttitudeController(kp=4.0, kd=0.3, target="follow"),
             SOFT if compliant else MOTOR)
    csv, npz = None, None
    for p in summary.write_data(r, tmp_path / "run", label="on"):
        if p.suffix == ".csv":
            csv = p
        else:
            npz = p
    assert csv is not None and npz is not None
    head = csv.read_text().splitlines()[0].split(",")
    names = [h.split(" [")[0] for h in head]
    assert names == list(r.table())
    assert "tau_cmd_phi [N m]" in head and "current_psi [A]" in head and "power_rho [W]" in head
    assert "w_C_z [rad/s]" in head and "ac_x [m/s^2]" in head and "t [s]" in head
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, names.index("tau_phi")], r.control.tau[:, 1], rtol=1e-9)
    with np.load(npz) as z:
        for f in dataclasses.fields(r.control):
            want = getattr(r.control, f.name)
            if want is None:  # a rigid run's rotors
                assert f"control.{f.name}" not in z and not compliant
            else:
                np.testing.assert_array_equal(z[f"control.{f.name}"], want)
        for name in DOCUMENTED:
            np.testing.assert_array_equal(z[name], getattr(r, name), err_msg=name)


def test_a_run_without_motors_has_no_control_columns_and_units_in_the_header(tmp_path):
    r = g.simulate(BAL, [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], (0.0, 0.1), t_eval=T_EVAL[:11])
    tab = r.table()
    assert set(_expected(r)) == set(tab) and not any(k.startswith("tau") for k in tab)
    r.to_csv(tmp_path / "u.csv", units=True)
    head = (tmp_path / "u.csv").read_text().splitlines()[0]
    assert head.startswith("t [s],rho [rad],phi [rad],psi [rad],rho_dot [rad/s]")
    with pytest.raises(g.InvalidParameterError, match="digits"):
        r.to_csv(tmp_path / "v.csv", digits=0)


def test_a_study_data_file_holds_the_events_and_impacts(tmp_path):
    stop = g.events.JointStop("phi", -0.2, 0.2, restitution=0.5)
    r = g.simulate(g.GimbalParams(), [0.0, 0.15, 0.0], [0.0, 3.0, 0.0], (0.0, 0.3),
                   joint_stops=[stop], events=[lambda t, y: y[1] - 0.1])  # fmt: skip
    assert r.impacts and r.t_events is not None and r.t_events[0].size
    (npz,) = [p for p in summary.write_data(r, tmp_path / "ev", csv=False)]
    with np.load(npz) as z:
        np.testing.assert_array_equal(z["t_events.0"], r.t_events[0])
        np.testing.assert_array_equal(z["y_events.0"], r.y_events[0])
        assert tuple(z["impact_fields"]) == g.Impact._fields
        np.testing.assert_array_equal(z["impacts"], np.array([tuple(i) for i in r.impacts]))
