"""The static equilibrium: zero generalized gravity force (from gimbal_rs.forcing at qd = 0), a
positive semi-definite Hessian, the closed form of the level unbalanced case, and rest."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs.equilibrium import equilibrium
from gimbal_rs.errors import InvalidParameterError


def _hessian(p, q, base, h=1e-5):
    cols = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        gp = -g.forcing(p, q + e, np.zeros(3), base=base)
        gm = -g.forcing(p, q - e, np.zeros(3), base=base)
        cols.append((gp - gm) / (2 * h))
    H = np.array(cols).T
    return 0.5 * (H + H.T)


CASES = [
    (g.GimbalParams(), g.FixedBase(0.0)),
    (g.GimbalParams(), g.FixedBase(0.3)),
    (g.GimbalParams.balanced(), g.FixedBase(0.3)),
    (g.GimbalParams(L1a=0.1, camera_offset=[0.02, 0.01, 0.03]), g.FixedBase(-0.5)),
    (g.GimbalParams(), g.PrescribedBase(roll=0.1, pitch=-0.2, yaw=0.4, px=0.3)),
]


@pytest.mark.parametrize(("params", "base"), CASES)
def test_gravity_force_vanishes_and_the_rest_is_stable(params, base):
    q = equilibrium(params, base)
    f = g.forcing(params, q, np.zeros(3), base=base)
    assert np.abs(f).max() < 1e-9
    lam = np.linalg.eigvalsh(_hessian(params, q, base))
    assert lam.min() > -1e-6
    info = equilibrium(params, base, full_output=True)
    np.testing.assert_allclose(info.curvatures, lam, atol=1e-5)


def test_level_unbalanced_closed_form_and_the_mirror_guess():
    p = g.GimbalParams()
    cx, _, cz = np.asarray(p.camera_offset)
    phi = math.atan2(p.mc * cx, (p.m3 + p.mc) * p.L2b - p.mc * cz)
    q = equilibrium(p)
    np.testing.assert_allclose(q, [0.0, -phi, math.pi / 2], atol=1e-8)
    q2 = equilibrium(p, guess=(0.0, 0.3, -1.5))
    np.testing.assert_allclose(q2, [0.0, phi, -math.pi / 2], atol=1e-8)
    info = equilibrium(p, full_output=True)
    assert info.neutral  # rho on a level base


def test_balanced_rests_level_and_keeps_neutral_angles():
    q = equilibrium(g.GimbalParams.balanced(), guess=(0.2, 0.1, -0.4))
    np.testing.assert_allclose(q, [0.2, 0.0, -0.4], atol=1e-8)


def test_released_at_equilibrium_it_stays():
    p = g.GimbalParams(damping=(0.0, 0.0, 0.0))
    base = g.FixedBase(0.2)
    q = equilibrium(p, base)
    r = g.simulate(p, q, [0, 0, 0], (0.0, 2.0), base=base, rtol=1e-10, atol=1e-12)
    assert np.abs(r.q - q).max() < 1e-7


def test_prescribed_pose_matches_fixed_tilt():
    p = g.GimbalParams()
    a = equilibrium(p, g.FixedBase(0.25))
    b = equilibrium(p, g.PrescribedBase(pitch=g.profiles.sine(0.25, 1.0, math.pi / 2)), t=0.0)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_bad_inputs():
    with pytest.raises(InvalidParameterError, match="force-driven"):
        equilibrium(g.GimbalParams(), g.ForceDrivenBase())
    with pytest.raises(InvalidParameterError, match="guess"):
        equilibrium(g.GimbalParams(), guess=(0.0, math.nan, 0.0))
