"""Issue 25's compliant joints: ``Motor(stiffness=K, stiffness_damping=c, encoder=...)``, a
torsional spring and damper between each motor's rotor (its ``armature``, then a body of its
own) and its link, the standard flexible-joint model (docs/MODEL.md, "Compliant joints")."""

from __future__ import annotations

import math

import pytest

from gimbal_rs import control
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
