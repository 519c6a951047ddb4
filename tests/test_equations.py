"""The Rust fast path (gimbal_rs.mass_matrix, gimbal_rs.forcing) against the sympy reference."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sympy")

import gimbal_rs  # noqa: E402
from gimbal_rs import profiles as P  # noqa: E402
from gimbal_rs import reference as ref  # noqa: E402
from gimbal_rs.base import FixedBase, ForceDrivenBase, PrescribedBase  # noqa: E402
from gimbal_rs.params import GimbalParams  # noqa: E402

N_STATES = 200
RTOL = 1e-10
KINDS = ("fixed", "force", "prescribed")


def _spd_inertia(rng, scale):
    """A random inertia tensor obeying the triangle inequality, in a random orientation."""
    s = rng.uniform(0.05, 1.0, 3) * scale
    d = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    qm, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return qm @ np.diag(d) @ qm.T


def _random_params(rng):
    return GimbalParams(
        m1=rng.uniform(0.1, 1.0),
        m2=rng.uniform(0.1, 1.0),
        m3=rng.uniform(0.1, 1.0),
        mc=rng.uniform(0.2, 1.5),
        L1a=rng.uniform(0.03, 0.25),
        L1b=rng.uniform(0.03, 0.25),
        L2a=rng.uniform(0.03, 0.25),
        L2b=rng.uniform(0.03, 0.25),
        Lcam=rng.uniform(0.05, 0.2),
        Hcam=rng.uniform(0.03, 0.1),
        g=rng.uniform(1.0, 20.0),
        h0=rng.uniform(-1.0, 1.0),
        camera_offset=rng.uniform(-0.1, 0.1, 3),
        I2=_spd_inertia(rng, 1e-4),
        I3=_spd_inertia(rng, 1e-4),
        Ic=_spd_inertia(rng, 1e-3),
        damping=rng.uniform(0.0, 0.05, 3),
    )


def _random_sines(rng, amp, k=2):
    return P.sum_of_sines(
        rng.uniform(-amp, amp, k),
        rng.uniform(0.1, 3.0, k),
        rng.uniform(0.0, 2 * np.pi, k),
        offset=rng.uniform(-amp, amp),
    )


def _random_base(rng, kind):
    if kind == "fixed":
        return FixedBase(rng.uniform(-np.pi, np.pi))
    if kind == "force":
        return ForceDrivenBase(force=_random_sines(rng, 3.0), theta=_random_sines(rng, 0.6))
    return PrescribedBase(
        px=_random_sines(rng, 0.05),
        py=_random_sines(rng, 0.05),
        pz=_random_sines(rng, 0.05),
        roll=_random_sines(rng, 0.5),
        pitch=_random_sines(rng, 0.5),
        yaw=_random_sines(rng, 0.5),
    )


def _random_state(rng, n):
    q = rng.uniform(-np.pi, np.pi, n)
    if n == 4:
        q[3] = rng.uniform(-1.0, 1.0)
    return q, rng.uniform(-3.0, 3.0, n)


def _assert_close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    err = np.max(np.abs(a - b))
    assert err <= RTOL * (np.max(np.abs(b)) + 1e-300), f"{what}: |rust - ref| = {err:.3e}\n{a}\n{b}"


def _cases(kind, seed, with_torques):
    rng = np.random.default_rng(seed)
    for i in range(N_STATES):
        if i % 10 == 0:  # a new parameter set and base every 10 states
            p = _random_params(rng)
            base = _random_base(rng, kind)
            tq = [_random_sines(rng, 0.2), rng.uniform(-0.2, 0.2), P.sine(0.1, 1.3)]
        q, qd = _random_state(rng, base.n_coords)
        t = rng.uniform(0.0, 10.0)
        yield p, base, q, qd, t, (tq if with_torques else None)


def _where(p, base, q, qd, t):
    return f"params={p!r}\nbase={base!r}\nq={q.tolist()} qd={qd.tolist()} t={t}"


@pytest.mark.parametrize("kind", KINDS)
def test_mass_matrix_matches_reference(kind):
    for p, base, q, qd, t, _ in _cases(kind, 10 + KINDS.index(kind), False):
        a = gimbal_rs.mass_matrix(p, q, t=t, base=base)
        b = ref.mass_matrix(p, q, t=t, base=base)
        _assert_close(a, b, f"M, {kind} base\n{_where(p, base, q, qd, t)}")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("with_torques", [False, True])
def test_forcing_matches_reference(kind, with_torques):
    seed = 20 + KINDS.index(kind) + 3 * with_torques
    for p, base, q, qd, t, tq in _cases(kind, seed, with_torques):
        a = gimbal_rs.forcing(p, q, qd, t=t, base=base, torques=tq)
        b = ref.forcing(p, q, qd, t=t, base=base, torques=tq)
        _assert_close(a, b, f"f, {kind} base\n{_where(p, base, q, qd, t)}")


@pytest.mark.parametrize("kind", KINDS)
def test_forcing_matches_reference_for_the_default_and_balanced_presets(kind):
    rng = np.random.default_rng(30 + KINDS.index(kind))
    for p in (GimbalParams(), GimbalParams.balanced(), GimbalParams(damping=[0.01, 0.02, 0.03])):
        for _ in range(20):
            base = _random_base(rng, kind)
            q, qd = _random_state(rng, base.n_coords)
            t = rng.uniform(0.0, 10.0)
            where = _where(p, base, q, qd, t)
            a = gimbal_rs.mass_matrix(p, q, t=t, base=base)
            _assert_close(a, ref.mass_matrix(p, q, t=t, base=base), f"M, {kind}\n{where}")
            a = gimbal_rs.forcing(p, q, qd, t=t, base=base)
            _assert_close(a, ref.forcing(p, q, qd, t=t, base=base), f"f, {kind}\n{where}")


def test_point_mass_balanced_camera_mass_matrix_is_singular_in_both():
    """The report's balanced point-mass camera: zero psi row and column in both paths."""
    p = GimbalParams(L2a=GimbalParams().L1a, camera_offset=[0.0, 0.0, GimbalParams().L2b])
    q = np.array([0.3, 0.7, -0.2])
    a = gimbal_rs.mass_matrix(p, q)
    b = ref.mass_matrix(p, q)
    _assert_close(a, b, "M, balanced point-mass camera")
    assert np.max(np.abs(a[2])) <= 1e-14 * np.max(np.abs(a))
