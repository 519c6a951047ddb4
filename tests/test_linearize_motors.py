"""Issue 25: ``linearize`` and ``natural_frequencies`` take ``motors=``, the plant the motors make
(open loop): each rotor's inertia on M's diagonal, viscous friction and the smoothed Coulomb
friction's slope in the damping, the command through the torque limit. Checked against the
closed forms of each term, against central differences of the powered model's q'', and against
small free swings through ``simulate`` with the motors on."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs import designer as D
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.summary import oscillation

P = g.GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10])  # nose-heavy: three modes
HAND = g.PrescribedBase(yaw=g.profiles.sine(0.05, 2.0), pitch=g.profiles.sine(0.03, 3.0))
Q, QD, T = np.array([0.2, 1.3, -0.4]), np.array([0.3, -0.2, 0.5]), 0.31


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return a[3:, :3], a[3:, 3:]


def test_the_rotor_inertia_adds_to_the_mass_matrix_in_a() -> None:
    """A's lower blocks are M^-1 (df/dq, df/dqd) where q'' = 0 (a rest pose on a still handle):
    with rotor inertias J on the joints they are (M + diag J)^-1 times the same derivatives.
    B is (M + diag J)^-1 at any state."""
    j = np.array([3e-5, 2e-5, 1e-5])
    motors = [control.Motor(armature=float(x)) for x in j]
    still = g.FixedBase(theta=0.1)
    rest = np.asarray(g.equilibrium(P, still, guess=(0.0, 0.1, -1.0)), dtype=np.float64)
    for q, qd, base in ((rest, np.zeros(3), still), (Q, QD, HAND)):
        a0, b0 = D.linearize(P, q, qd, base=base, t=T)
        a1, b1 = D.linearize(P, q, qd, base=base, t=T, motors=motors)
        m = g.mass_matrix(P, q, t=T, base=base)
        m1 = g.Model(P, base=base, motors=motors).mass_matrix(q, t=T)
        np.testing.assert_allclose(m1, m + np.diag(j), rtol=0, atol=1e-18)
        if base is still:
            k0, c0 = _split(a0)
            k1, c1 = _split(a1)
            np.testing.assert_allclose(k1, np.linalg.solve(m1, m @ k0), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(c1, np.linalg.solve(m1, m @ c0), rtol=1e-9, atol=1e-9)
        # B is M^-1 for the joint torques: the rotors' inertia is part of it.
        np.testing.assert_allclose(b0[3:], np.linalg.inv(m), rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(b1[3:], np.linalg.inv(m1), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("kind", ["viscous", "coulomb"])
def test_friction_enters_the_damping_block_with_its_slope(kind: str) -> None:
    """Viscous friction c adds -M^-1 diag(c) to dqd''/dqd; the smoothed Coulomb friction
    F qd / sqrt(qd^2 + w^2) (docs/MODEL.md) adds its slope F w^2 / (qd^2 + w^2)^(3/2)."""
    c = np.array([2e-3, 1e-3, 5e-4])
    w = 0.05
    if kind == "viscous":
        motors = [control.Motor(viscous=float(x)) for x in c]
        slope_at = lambda qd: c  # noqa: E731
    else:
        motors = [control.Motor(coulomb=float(x), coulomb_width=w) for x in c]
        slope_at = lambda qd: c * w**2 / (qd**2 + w**2) ** 1.5  # noqa: E731
    for qd in (np.zeros(3), np.array([0.01, -0.03, 0.02])):
        a0, _ = D.linearize(P, Q, qd, base=HAND, t=T)
        a1, _ = D.linearize(P, Q, qd, base=HAND, t=T, motors=motors)
        m = g.mass_matrix(P, Q, t=T, base=HAND)
        np.testing.assert_allclose(a1[3:, 3:] - a0[3:, 3:],
                                   -np.linalg.solve(m, np.diag(slope_at(qd))),
                                   rtol=1e-8, atol=1e-12)  # fmt: skip
        if not qd.any():  # friction is zero at rest: q'' and its q-derivatives are unchanged
            np.testing.assert_allclose(a1[3:, :3], a0[3:, :3], rtol=1e-12, atol=1e-12)


def test_linearize_with_motors_is_the_derivative_of_the_powered_dynamics() -> None:
    """Central differences of q'' = M^-1 f of ``gimbal_rs.Model(motors=...)`` (torques as the
    motors' open-loop commands), the command inside the torque limit."""
    motor = control.Motor(torque_limit=0.5, armature=2e-5, viscous=1e-3, coulomb=2e-3,
                          coulomb_width=0.2)  # fmt: skip
    tau = np.array([0.01, -0.02, 0.015])
    a, b = D.linearize(P, Q, QD, base=HAND, t=T, tau=tau, motors=motor)

    def qdd(x: np.ndarray) -> np.ndarray:
        model = g.Model(P, base=HAND, motors=motor, torques=[float(v) for v in x[6:]])
        m, f = model.mass_and_forcing(x[:3], x[3:6], t=T)
        return np.linalg.solve(m, f)

    x0 = np.concatenate([Q, QD, tau])
    h = 1e-6
    jac = np.array([(qdd(x0 + h * e) - qdd(x0 - h * e)) / (2 * h) for e in np.eye(9)]).T
    np.testing.assert_allclose(a[3:], jac[:, :6], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b[3:], jac[:, 6:], rtol=1e-6, atol=1e-6)
    # Beyond the limit the command no longer moves anything.
    _, b_sat = D.linearize(P, Q, QD, base=HAND, t=T, tau=[0.0, 0.9, 0.0], motors=motor)
    assert np.all(b_sat[3:, 1] == 0.0) and np.any(b_sat[3:, 0] != 0.0)


def test_natural_frequencies_with_rotors_match_small_swings_with_the_motors_on() -> None:
    j = 4e-5
    motor = control.Motor(armature=j)
    bare = D.natural_frequencies(P, guess=(0.0, 0.1, -1.0))
    modes = D.natural_frequencies(P, guess=(0.0, 0.1, -1.0), motors=motor)
    np.testing.assert_array_equal(modes.q, bare.q)  # the rotors do not move the rest pose
    assert modes.frequency.size == bare.frequency.size >= 1
    assert np.all(modes.frequency < bare.frequency)  # more inertia, lower frequencies
    # The generalised eigenproblem K v = w^2 (M + J) v, from the bare model's K = -M A21.
    m = g.mass_matrix(P, bare.q)
    k = -m @ bare.A[3:, :3]
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(m + j * np.eye(3), k)).real)
    w2 = w2[w2 > 1e-6 * w2.max()]
    np.testing.assert_allclose(np.sort(modes.frequency), np.sqrt(w2) / (2 * math.pi), rtol=1e-9)
    for f, shape in zip(modes.frequency, modes.shape, strict=True):
        period = 1.0 / f
        t = np.linspace(0.0, 6 * period, 6001)
        r = g.simulate(P, modes.q + 1e-4 * shape, np.zeros(3), (0.0, t[-1]), t_eval=t,
                       rtol=1e-11, atol=1e-14, motors=motor)  # fmt: skip
        i = int(np.argmax(np.abs(shape)))
        assert oscillation(r.t, r.q[:, i]).period == pytest.approx(period, rel=2e-4)


def test_a_bad_motors_argument_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match="motors"):
        D.linearize(P, Q, QD, motors="strong")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="motors"):
        D.natural_frequencies(P, motors=[control.Motor()] * 2)
