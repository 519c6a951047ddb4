"""The transmissibility study's full 3x3 (the camera's small rotation about each world axis per
unit small handle rotation about each, magnitude and phase) against an independent calculation:
``simulate`` instead of the Monte Carlo lanes, the core's own R_C instead of the study's R_C from
the joint angles, scipy's rotation vectors, and a discrete Fourier projection over whole periods
instead of the study's least-squares fit; and the cross-axis numbers measured by hand in issue
22 (0.2 deg handle pitch, 1 kHz hold controller, kp 20, kd 0.5: the camera turns about the
vertical by 0.03 of the pitch at 2 Hz, 0.19 at 5 Hz, 0.46 at 10 Hz)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import control
from gimbal_rs.control import analysis
from gimbal_rs.control import studies as cs

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

FREQS = (2.0, 5.0, 10.0)
AMP_DEG = 0.2
#: The by-hand check's motor: torque limits, no rotor and no friction.
BARE = control.Motor(torque_limit=1.2)


@pytest.fixture(scope="module")
def study() -> cs.TransmissibilityResult:
    return cs.transmissibility(freqs=FREQS, amplitude_deg=AMP_DEG, motor=BARE)


def _dft(t: np.ndarray, x: np.ndarray, f: float) -> np.ndarray:
    """Complex amplitude at f of x (n, 3) sampled uniformly over whole periods."""
    ph = np.exp(-2j * math.pi * f * t)[:, None]
    return np.asarray(2.0 / len(t) * np.sum((x - x.mean(axis=0)) * ph, axis=0))


def _independent(f: float, motor: control.Motor) -> np.ndarray:
    """T (3x3, motors on) at f from three simulate runs, scipy rotation vectors of
    R R(t_ref)^T of the core's R_H and R_C, and a DFT over the last 4 whole periods."""
    per = 50  # samples per period, uniform, so that the projection is exact for a pure sine
    t_end = 4.0 + 8.0 / f
    t = np.arange(round(t_end * f * per) + 1) / (f * per)
    fit = np.arange(len(t) - 4 * per - 1, len(t) - 1)  # 4 whole periods, end point excluded
    amp = math.radians(AMP_DEG)
    cam, hand = np.empty((3, 3), complex), np.empty((3, 3), complex)
    for j, ch in enumerate(("roll", "pitch", "yaw")):
        base = g.PrescribedBase(**{ch: g.profiles.sine(amp, f)})
        s = g.simulate(g.GimbalParams.balanced(), cs.TRANSMISSIBILITY_Q0, [0, 0, 0],
                       (0.0, float(t[-1])), base=base, t_eval=t, motors=motor,
                       controller=cs.HOLD, rtol=1e-9, atol=1e-11)  # fmt: skip
        assert s.success
        for r, out in ((s.R_C[fit], cam), (s.R_H[fit], hand)):
            v = Rotation.from_matrix(r @ r[0].T).as_rotvec()
            out[:, j] = _dft(t[fit], v, f)
    return np.asarray(cam @ np.linalg.inv(hand))


def test_the_3x3_agrees_with_an_independent_calculation(study: cs.TransmissibilityResult) -> None:
    assert study.on.shape == study.off.shape == (len(FREQS), 3, 3)
    assert np.all(np.isfinite(study.on)) and np.all(np.isfinite(study.off))
    for k, f in enumerate(FREQS):
        want = _independent(f, BARE)
        got = study.on[k]
        # every term, to 0.1 % of the largest term at that frequency
        scale = float(np.max(np.abs(want)))
        assert np.max(np.abs(got - want)) < 1e-3 * scale, (f, got, want)
        # the phases of the terms that matter (above 1 % of the largest), to 1 deg
        big = np.abs(want) > 0.01 * scale
        dphi = np.degrees(np.angle(got[big] / want[big]))
        assert np.all(np.abs(dphi) < 1.0), (f, dphi)


def test_the_cross_axis_numbers_measured_by_hand(study: cs.TransmissibilityResult) -> None:
    # camera about world z (the vertical) per handle about world y (pitch), to the two decimals
    # the issue gives them with
    z_per_y = np.abs(study.on[:, 2, 1])
    for got, want in zip(z_per_y, (0.03, 0.19, 0.46), strict=True):
        assert abs(got - want) <= 0.005 + 1e-12, (z_per_y, want)
    # ... and it is no small term: at 10 Hz it is twenty-odd times the on-axis pitch response
    assert z_per_y[-1] > 5 * abs(study.on[-1, 1, 1])


def test_the_rotation_vector_is_scipys() -> None:
    rng = np.random.default_rng(22)
    v = rng.normal(size=(200, 3))
    v *= rng.uniform(1e-9, 3.0, size=(200, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    r = Rotation.from_rotvec(v).as_matrix()
    np.testing.assert_allclose(analysis.rotation_vector(r), v, rtol=1e-9, atol=1e-15)
    assert np.all(analysis.rotation_vector(np.eye(3)[None]) == 0.0)


def test_complex_amplitude_reads_magnitude_and_phase() -> None:
    t = np.linspace(0.0, 2.0, 801)
    x = 0.3 * np.cos(2 * math.pi * 3.0 * t + 0.7) + 0.1 + 0.05 * t
    c = cs.complex_amplitude(t, x, 3.0)
    assert abs(abs(c) - 0.3) < 1e-12 and abs(np.angle(c) - 0.7) < 1e-12


def test_the_files_hold_all_nine_magnitudes_and_phases(
    study: cs.TransmissibilityResult, tmp_path: Path
) -> None:
    written = cs.write_transmissibility(tmp_path, study)
    assert all(p.exists() for p in written)
    with (tmp_path / "transmissibility.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(FREQS)
    for key, m in study.settings().items():
        for i, a in enumerate(cs.AXES):
            for j, b in enumerate(cs.AXES):
                name = f"{key}_camera_{a}_per_handle_{b}"
                mag = [float(r[name + "_mag"]) for r in rows]
                ph = [float(r[name + "_phase_deg"]) for r in rows]
                np.testing.assert_allclose(mag, np.abs(m[:, i, j]), rtol=1e-8, atol=1e-300)
                np.testing.assert_allclose(ph, np.degrees(np.angle(m[:, i, j])), atol=1e-6)
    with np.load(tmp_path / "transmissibility.npz") as npz:
        assert npz["on"].shape == (len(FREQS), 3, 3) and npz["on"].dtype == complex
        assert np.array_equal(npz["on"], study.on) and np.array_equal(npz["off"], study.off)
    md = (tmp_path / "summary.md").read_text()
    # the summary says the cross-axis number, not only the on-axis ones
    zy = abs(study.on[-1, 2, 1])
    assert "| on | z | y |" in md and f"{zy:.3g}" in md
