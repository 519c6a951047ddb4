"""Studies 2 and 3 of the motors-on issue against what they must show: the motors cut the
handle's rotation that reaches the camera; over an overhead pass the az-el mount's azimuth
must turn at v / offset through the zenith (the keyhole), while the 2.5-axis strategy tracks
with psi alone at v / distance, and the figures and summaries are written."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gimbal_rs.control import studies as cs


def test_the_motors_cut_the_transmitted_rotation() -> None:
    res = cs.transmissibility(freqs=[1.0, 8.0])
    assert res.on.shape == res.off.shape == (2, 3, 3)
    # about each excited axis: the unpowered camera at 1 Hz follows the handle, the held one
    # takes a few percent of it at either frequency
    on, off = (np.abs(np.diagonal(m, axis1=1, axis2=2)) for m in (res.on, res.off))
    assert np.all(off[0] > 0.8) and np.all(on < 0.05) and np.all(on > 0.0), (on, off)
    # ... but the held camera turns about the vertical when the handle rolls or pitches, more
    # the faster it does (issue 22: the term the one-axis study hid)
    z = np.abs(res.on[:, 2, :2])
    assert np.all(z[1] > 5 * z[0]) and np.all(z[1] > on[1, :2]), (z, on)


def test_overhead_pass_keyhole_and_the_2_5_axis_strategy(tmp_path: Path) -> None:
    e, v, h = 10.0, 70.0, 300.0
    azel = cs.overhead_pass(e, "az-el", half=3.0)
    track = cs.overhead_pass(e, "2.5-axis", half=3.0)
    rho_rate = np.max(np.abs(azel.qd_ref[:, 0]))
    assert math.isclose(rho_rate, v / e, rel_tol=0.01), rho_rate
    assert np.min(azel.pointing_index) < 0.05  # the keyhole overhead
    # The flight plane is fixed: phi is constant, psi turns at v / (closest distance).
    assert np.max(np.abs(track.qd_ref[:, 1])) < 1e-9
    psi_rate = np.max(np.abs(track.qd_ref[:, 2]))
    assert math.isclose(psi_rate, v / math.hypot(h, e), rel_tol=1e-3), psi_rate
    assert np.min(track.pointing_index) > 0.25
    assert np.max(track.error_deg) < 1e-3
    written = cs.write_overhead_pass(tmp_path, [azel, track])
    assert all(p.exists() for p in written)
    assert "az-el" in (tmp_path / "summary.md").read_text()
