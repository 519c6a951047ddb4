"""Figures, stills and the animation of real simulation results: files decode and are not blank."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import gimbal_rs
from gimbal_rs import plot, profiles
from gimbal_rs.base import FixedBase, ForceDrivenBase, PrescribedBase
from gimbal_rs.params import GimbalParams

T = np.linspace(0.0, 1.0, 201)


@pytest.fixture(scope="module")
def runs() -> list[tuple[str, object]]:
    bal = GimbalParams.balanced()
    unbal = GimbalParams.balanced(camera_offset=[0.04, 0.0, 0.04])
    q0, qd0 = [0.0, 0.7, 0.5], [1.0, 0.0, -0.8]
    hand = PrescribedBase(px=profiles.sine(0.004, 2.0), roll=profiles.sine(0.05, 1.5),
                          yaw=profiles.sine(0.04, 0.8))  # fmt: skip
    push = ForceDrivenBase(force=profiles.step(0.2, 2.0))
    return [
        ("balanced", gimbal_rs.simulate(bal, q0, qd0, (0.0, 1.0), t_eval=T)),
        ("unbalanced", gimbal_rs.simulate(unbal, q0, qd0, (0.0, 1.0), t_eval=T)),
        ("hand", gimbal_rs.simulate(unbal, q0, qd0, (0.0, 1.0), base=hand, t_eval=T)),
        ("push", gimbal_rs.simulate(unbal, q0 + [0.0], qd0 + [0.0], (0.0, 1.0), base=push,
                                    t_eval=T)),
    ]  # fmt: skip


def _check_png(path: Path, min_colors: int = 8) -> None:
    with Image.open(path) as im:
        im.load()
        assert im.format == "PNG"
        a = np.asarray(im.convert("RGB"), dtype=np.float64)
    assert a.shape[0] > 200 and a.shape[1] > 200
    assert a.std() > 5.0, "the image is blank"
    assert len(np.unique(a.reshape(-1, 3), axis=0)) >= min_colors
    dark = (a.sum(axis=2) < 300).mean()
    assert 0.002 < dark < 0.5, f"{dark:.3%} dark pixels: nothing drawn or all black"


@pytest.mark.parametrize("kind", sorted(plot.FIGURES))
def test_every_figure_renders(runs: list, kind: str, tmp_path: Path) -> None:
    fig = plot.figure(kind, runs, title="test")
    assert isinstance(fig, Figure)
    # A legend with every variant, axes labelled with units.
    texts = [t.get_text() for t in fig.legends[0].get_texts()] if fig.legends else []
    for ax in fig.axes:
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    assert {lab for lab, _ in runs} <= set(texts)
    for ax in fig.axes:
        if ax.get_visible():
            assert "(" in ax.get_ylabel() and ")" in ax.get_ylabel(), ax.get_ylabel()
    p = tmp_path / f"{kind}.png"
    fig.savefig(p, dpi=80)
    _check_png(p)


def test_single_result_and_mapping_forms(runs: list, tmp_path: Path) -> None:
    res = runs[0][1]
    for form in (res, {"only": res}, [res]):
        fig = plot.angles(form)
        fig.savefig(tmp_path / "a.png", dpi=60)
    assert plot.base_motion(runs[:2]) is None  # fixed bases only: nothing to show
    with pytest.raises(ValueError, match="unknown figure"):
        plot.figure("nope", runs)


def test_no_pyplot_state(runs: list) -> None:
    plot.energy(runs)
    plot.stills(runs[0][1], [0.0, 0.5])
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


def test_stills_png(runs: list, tmp_path: Path) -> None:
    p = tmp_path / "stills.png"
    fig = plot.stills(runs[2][1], [0.0, 0.3, 0.6, 1.0], title="hand")
    assert len(fig.axes) == 4
    fig.savefig(p, dpi=70)
    _check_png(p)
    plot.still(runs[0][1], 0.5).savefig(tmp_path / "one.png", dpi=70)
    _check_png(tmp_path / "one.png")


@pytest.mark.parametrize("which", [1, 3])
def test_animation_gif_has_many_distinct_frames(runs: list, which: int, tmp_path: Path) -> None:
    label, res = runs[which]
    paths = plot.animate(res, tmp_path / "anim.gif", frames=16, title=label, dpi=50, mp4=False)
    assert paths == [tmp_path / "anim.gif"]
    with Image.open(paths[0]) as im:
        assert im.format == "GIF"
        assert im.n_frames == 16
        frames = []
        for k in (0, 8, 15):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=np.float64))
    assert frames[0].std() > 5.0
    assert np.abs(frames[0] - frames[2]).mean() > 0.2, "the animation does not move"


def test_camera_azimuth_elevation() -> None:
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    az, el = plot.camera_azimuth_elevation(d)
    np.testing.assert_allclose(el, [0.0, 0.0, 90.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(az[:2], [0.0, 90.0], atol=1e-12)


def test_fixed_base_is_drawn_upright(runs: list) -> None:
    res = runs[0][1]
    assert isinstance(res.base, FixedBase)
    geo = plot._Geometry(res)
    handle = geo.handle(0)
    assert handle[1, 2] < handle[0, 2]  # the handle hangs below motor 1
