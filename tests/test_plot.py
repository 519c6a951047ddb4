"""Figures, stills and the animation of real simulation results: files decode and are not blank,
titles, labels and units say what is shown, animations keep time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import gimbal_rs
from gimbal_rs import plot, profiles
from gimbal_rs.base import FixedBase, ForceDrivenBase, PrescribedBase
from gimbal_rs.errors import GimbalError, InvalidParameterError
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


def _text_inside(fig: Figure, text) -> bool:
    fig.canvas.draw()
    box = text.get_window_extent(fig.canvas.get_renderer())
    w, h = fig.canvas.get_width_height()
    return bool(box.x0 >= 0 and box.y0 >= 0 and box.x1 <= w and box.y1 <= h)


def test_stills_keep_every_axis_label_and_the_trail_inside(runs: list) -> None:
    fig = plot.stills(runs[2][1], [0.0, 0.3, 0.6, 1.0], title="hand")
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            assert _text_inside(fig, axis.label), axis.label.get_text()

def test_the_lens_trail_stays_in_its_panel_on_a_translating_base() -> None:
    # The handle travels 0.6 m in a second: the view follows it, and the trail of the last
    # second would reach across the neighbouring panels unless it is clipped to the box.
    walk = PrescribedBase(px=profiles.sine(0.3, 0.5, phase=-np.pi / 2, offset=0.3))
    res = gimbal_rs.simulate(GimbalParams.balanced(), [0.0, 0.7, 0.5], [1.0, 0.0, -0.8],
                             (0.0, 1.0), base=walk, t_eval=T)  # fmt: skip
    fig = plot.stills(res, [0.0, 0.5, 1.0])
    assert "following the handle" in fig.get_supxlabel()
    blanked = 0
    for ax in fig.axes:
        (trail,) = [line for line in ax.lines if line.get_alpha() == 0.45]
        pts = np.stack(trail.get_data_3d(), axis=1)
        blanked += int(np.isnan(pts).any(axis=1).sum())
        inside = pts[~np.isnan(pts).any(axis=1)]
        assert len(inside) > 0
        for k, lim in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
            assert np.all((inside[:, k] >= lim[0]) & (inside[:, k] <= lim[1]))
    assert blanked > 0


def test_stills_view_and_follow_are_set_and_said(runs: list) -> None:
    res = runs[2][1]
    fig = plot.stills(res, [0.0, 1.0], view=(35.0, -120.0), follow=True)
    assert all((ax.elev, ax.azim) == (35.0, -120.0) for ax in fig.axes)
    note = fig.get_supxlabel()
    assert "elevation 35°, azimuth -120°" in note and "following the handle" in note
    fixed = plot.stills(res, [0.0, 1.0], follow=False)
    assert "fixed in space" in fixed.get_supxlabel()
    lims = [ax.get_xlim() for ax in fixed.axes]
    assert lims[0] == lims[1]  # one box for every panel
    assert fixed.get_suptitle() == "3D stills"
    with pytest.raises(InvalidParameterError, match="elevation, azimuth"):
        plot.stills(res, [0.0], view=(10.0,))


def test_titles_belong_to_the_figure_not_the_study(runs: list) -> None:
    titles = {}
    for kind in plot.FIGURES:
        fig = plot.figure(kind, runs, title="balance")
        assert fig is not None
        head = fig.get_suptitle()
        assert head.startswith("balance: ") and "\n" not in head
        titles[kind] = head
    assert len(set(titles.values())) == len(titles)
    assert titles["camera_force"] == "balance: force on the camera, in frame C"
    assert plot.angles(runs).get_suptitle() == "Joint angles and base displacement"


def test_energy_says_drift_or_work_done(runs: list) -> None:
    fixed = plot.energy(runs[:2])  # fixed bases, no damping: E is conserved
    assert "drift" in fixed.axes[0].get_ylabel() and "drift" in fixed.get_suptitle()
    driven = plot.energy(runs[2:])  # a hand and a push: the change is work done
    assert "work done" in driven.axes[0].get_ylabel()
    assert "drift" not in driven.get_suptitle()
    damped = gimbal_rs.simulate(
        GimbalParams.balanced(damping=[0.01] * 3), [0.0, 0.7, 0.5], [1.0, 0.0, -0.8],
        (0.0, 0.5), t_eval=T[:101],
    )  # fmt: skip
    assert "work done" in plot.energy(damped).axes[0].get_ylabel()


def test_base_motion_shows_the_channels_that_move_read_from_the_result(runs: list) -> None:
    fig = plot.base_motion(runs)
    assert fig is not None
    labels = [ax.get_ylabel() for ax in fig.axes]
    # The hand moves px, roll and yaw; the push moves px and has a force; nothing moves py, pz
    # or pitch.
    assert labels == [
        "base px (mm)",
        "base roll (deg)",
        "base yaw (deg)",
        "force on base F (N)",
    ]
    assert "py, pz, pitch constant" in fig.get_suptitle()
    hand = runs[2][1]
    ch = plot._base_channels(hand)
    np.testing.assert_allclose(ch[:, 0], 0.004 * np.sin(2 * np.pi * 2.0 * T), atol=1e-12)
    np.testing.assert_allclose(ch[:, 3], 0.05 * np.sin(2 * np.pi * 1.5 * T), atol=1e-12)
    np.testing.assert_allclose(ch[:, 5], 0.04 * np.sin(2 * np.pi * 0.8 * T), atol=1e-12)
    np.testing.assert_allclose(ch[:, [1, 2, 4]], 0.0, atol=1e-12)
    push = runs[3][1]
    np.testing.assert_allclose(plot._base_channels(push)[:, 0], push.coordinate("x"), atol=1e-15)
    # A free slide that nobody pushes: its motion, and no panel of zero force.
    slide = ForceDrivenBase(theta=profiles.sine(0.2, 1.0))
    free = gimbal_rs.simulate(GimbalParams.balanced(), [0.0, 0.7, 0.5, 0.0], [0.0] * 4,
                              (0.0, 1.0), base=slide, t_eval=T)  # fmt: skip
    fig = plot.base_motion(free)
    assert fig is not None
    assert [ax.get_ylabel() for ax in fig.axes] == ["base px (mm)", "base pitch θ (deg)"]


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


def _gif_durations(path: Path) -> list[int]:
    out = []
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            out.append(int(im.info["duration"]))
    return out


@pytest.mark.parametrize("fps", [None, 14.75, 7.0])
def test_gif_keeps_time(runs: list, fps: float | None, tmp_path: Path) -> None:
    res = runs[0][1]  # 1 s: by default 12 frames play in real time, 11 intervals per second
    paths = plot.animate(res, tmp_path / "a.gif", frames=12, fps=fps, dpi=30, mp4=False)
    d = _gif_durations(paths[0])
    rate = 11.0 if fps is None else fps
    assert len(d) == 12 and all(x % 10 == 0 and x >= 10 for x in d)
    # The total is right to GIF's 10 ms unit (truncating each frame to 10 ms played 10-15 %
    # fast), and so is every partial sum.
    assert abs(sum(d) - 12 * 1000 / rate) <= 5
    assert np.all(np.abs(np.cumsum(d) - np.arange(1, 13) * 1000 / rate) <= 5)


def test_frame_durations_spread_the_rounding() -> None:
    d = plot._frame_durations(60, 14.75)
    assert set(d) == {60, 70} and sum(d) == 4070
    assert plot._frame_durations(3, 25.0) == [40, 40, 40]


@pytest.mark.parametrize("fps", [120.0, 0.0, -3.0, "fast"])
def test_animation_refuses_bad_frame_rates(runs: list, fps: object, tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match="fps"):
        plot.animate(runs[0][1], tmp_path / "a.gif", frames=4, fps=fps, mp4=False)  # type: ignore[arg-type]


def test_mp4_needs_ffmpeg(runs: list, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plot, "ffmpeg_executable", lambda: None)
    with pytest.raises(GimbalError, match="ffmpeg"):
        plot.animate(runs[0][1], tmp_path / "a.gif", frames=4, mp4=True)
    # By default, without ffmpeg, only the GIF is written.
    assert plot.animate(runs[0][1], tmp_path / "b.gif", frames=4, dpi=30) == [tmp_path / "b.gif"]


def test_mp4_has_the_frames_at_the_frame_rate(runs: list, tmp_path: Path) -> None:
    ffmpeg = pytest.importorskip("imageio_ffmpeg")  # the test extra bundles an ffmpeg
    exe = plot.ffmpeg_executable()
    assert exe is not None
    res = runs[3][1]
    paths = plot.animate(res, tmp_path / "a.gif", frames=24, fps=12.5, dpi=40, mp4=True)
    assert paths == [tmp_path / "a.gif", tmp_path / "a.mp4"]
    nframes, secs = ffmpeg.count_frames_and_secs(str(paths[1]))
    assert nframes == 24 and abs(secs - 24 / 12.5) < 0.02  # the frame rate as asked, not rounded
    raw = subprocess.run(
        [exe, "-v", "error", "-i", str(paths[1]), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True,
        check=True,
    ).stdout
    frames = np.frombuffer(raw, dtype=np.uint8).reshape(24, 200, 200, 3)  # 5 in at 40 dpi
    assert frames[0].std() > 5.0
    assert np.abs(frames[0].astype(float) - frames[-1]).mean() > 0.2, "the video does not move"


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


# -- issue 22: every drawn artist in the legend, nothing hidden, axes from the data -------------
def _rgba(c: object) -> tuple[float, ...]:
    from matplotlib.colors import to_rgba

    return tuple(round(x, 6) for x in to_rgba(c))  # type: ignore[arg-type]


_DASHES = {"solid": "-", "dashed": "--", "dashdot": "-.", "dotted": ":"}


def _key(a: object) -> tuple[object, ...]:
    """What tells a line or an outline apart: its colour and line style."""
    from matplotlib.lines import Line2D

    if isinstance(a, Line2D):
        return (_rgba(a.get_color()), _DASHES.get(a.get_linestyle(), a.get_linestyle()))
    ls = a.get_linestyle()  # type: ignore[attr-defined]
    return (_rgba(a.get_edgecolor()), _DASHES.get(ls, ls))  # type: ignore[attr-defined]


def _legend_keys(fig: Figure) -> list[tuple[object, ...]]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [_key(h) for leg in legends for h in leg.legend_handles]


def assert_every_artist_in_legend(fig: Figure) -> None:
    """Every line and histogram outline drawn has its colour in the legend (a marker or bar of
    a design's own colour counts as that design's), the legend's entries are told apart by
    colour and style, and no histogram is a filled translucent block."""
    keys = _legend_keys(fig)
    assert len(set(keys)) == len(keys), f"two legend entries look the same: {keys}"
    colors = {k[0] for k in keys}
    for ax in fig.axes:
        for a in [*ax.lines, *ax.patches]:
            if hasattr(a, "get_xdata") and len(a.get_xdata()) == 0:
                continue
            c = _key(a)[0]
            assert c in colors, f"{ax.get_xlabel() or ax.get_ylabel()}: {a} not in the legend"
        for p in ax.patches:
            assert not p.get_fill() or p.get_alpha() in (None, 1.0), "translucent filled patch"


@pytest.fixture(scope="module")
def passes() -> list:
    from gimbal_rs.control import studies as cs

    return [cs.overhead_pass(e, s, half=3.0) for e in (1.0, 50.0) for s in cs.STRATEGIES]


def test_overhead_pass_axes_from_the_data_and_a_labelled_limit(passes: list) -> None:
    from gimbal_rs.control import studies as cs

    fig = cs.overhead_pass_figure(passes)
    assert_every_artist_in_legend(fig)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("torque limit" in t and f"{cs.MOTOR.torque_limit:g} N m" in t for t in texts)
    err_axes = [ax for ax in fig.axes if "pointing error" in ax.get_ylabel()]
    assert err_axes and err_axes[0].get_yscale() == "log"
    bottom = err_axes[0].get_ylim()[0]
    for r in passes:
        # the 2.5-axis strategy's ~1e-7 deg error is drawn above the floor, not flat on it
        assert bottom < 0.5 * float(np.median(r.error_deg[r.error_deg > 0])), (r.strategy, bottom)
        assert np.mean(r.error_deg > bottom) > 0.9
    # a zoomed panel of the +-1 s around the overhead instant, for every quantity
    zoomed = [ax for ax in fig.axes if ax.get_xlim() == (-cs.PASS_ZOOM, cs.PASS_ZOOM)]
    assert len(zoomed) == 4 and cs.PASS_ZOOM == 1.0


def test_log_floor_lies_below_every_curve() -> None:
    from gimbal_rs.control import studies as cs

    a = np.r_[0.0, np.full(99, 2e-7)]
    b = np.full(100, 3e-3)
    assert cs.log_floor([a, b]) == pytest.approx(1e-8)
    assert cs.log_floor([np.zeros(5)]) == 1.0


@pytest.fixture(scope="module")
def mc_designs() -> dict:
    from gimbal_rs import control
    from gimbal_rs import montecarlo as mc

    p = GimbalParams.balanced()
    motor = control.Motor(torque_limit=1.2, kt=0.3, resistance=8.0)
    ctl = control.AttitudeController(kp=20.0, kd=0.5, target="hold", rate=1000.0,
                                     feedforward="gravity")  # fmt: skip
    q0 = mc.Initial(mode="given", q=[0.0, 1.5707963, 0.0])
    kw = {"t_end": 0.3, "initial": q0, "motors": motor}
    return {
        "balanced, motors on": mc.monte_carlo(p, 8, controller=ctl, **kw),
        "nose-heavy, motors on": mc.monte_carlo(
            GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10]), 8, controller=ctl, **kw),
        "balanced, motors off": mc.monte_carlo(p, 8, **kw),
    }


def test_mc_comparison_outlines_every_design_and_shows_the_motors(mc_designs: dict) -> None:
    from gimbal_rs import mcplot

    assert all(r.ok.all() for r in mc_designs.values())
    fig = mcplot.plot_comparison(mc_designs)
    assert_every_artist_in_legend(fig)
    labels = {ax.get_xlabel() for ax in fig.axes if ax.get_visible()}
    from gimbal_rs.montecarlo import METRICS

    for name, _, _ in mcplot.MOTOR_COLUMNS:
        assert METRICS[name].axis_label in labels, name
    # histograms are outlines, each design its own colour and line style
    for ax in fig.axes:
        assert all(not p.get_fill() for p in ax.patches)
    # no motors, no motor panels
    off = {"off": mc_designs["balanced, motors off"]}
    labels = {ax.get_xlabel() for ax in mcplot.plot_comparison(off).axes if ax.get_visible()}
    assert not any(METRICS[n].axis_label in labels for n, _, _ in mcplot.MOTOR_COLUMNS)


def test_stabilised_figures_hide_no_run(mc_designs: dict) -> None:
    from gimbal_rs import control
    from gimbal_rs.control import analysis

    hand = PrescribedBase(pitch=profiles.sine(0.05, 3.0), yaw=profiles.sine(0.05, 1.0))
    motor = control.Motor(torque_limit=1.2, kt=0.3, resistance=8.0)
    ctl = control.AttitudeController(kp=20.0, kd=0.5, target="follow", rate=1000.0)
    t = np.linspace(0.0, 1.0, 201)
    q0 = [0.0, 1.5707963, 0.0]
    runs = [
        (lab, gimbal_rs.simulate(p, q0, [0, 0, 0], (0.0, 1.0), base=hand, t_eval=t, motors=motor,
                                 controller=c))  # fmt: skip
        for lab, p, c in (
            ("balanced, on", GimbalParams.balanced(), ctl),
            ("nose-heavy, on", GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10]), ctl),
            ("balanced, off", GimbalParams.balanced(), None),
            ("nose-heavy, off", GimbalParams.balanced(camera_offset=[0.015, 0.0, 0.10]), None),
        )
    ]
    att = analysis.attitude_error(runs)
    assert_every_artist_in_legend(att)
    # one panel per run: no run drawn over another
    drawn = [ax for ax in att.axes if any(len(ln.get_xdata()) for ln in ax.lines)]
    assert len(drawn) == len(runs)
    for ax, (label, _) in zip(drawn, runs, strict=True):
        assert ax.get_title(loc="left").startswith(label)
        assert len({_key(ln)[0] for ln in ax.lines if len(ln.get_xdata())}) == 1
    tau = analysis.motor_torque(runs)
    assert_every_artist_in_legend(tau)
    texts = [t.get_text() for t in tau.legends[0].get_texts()]
    assert "torque limit ±1.2 N m" in texts


# -- issue 22: every shipped study writes an animation and stills ------------------------------
def test_every_shipped_study_asks_for_an_animation_and_stills() -> None:
    from gimbal_rs import scenario
    from gimbal_rs.studies.catalog import BUILTIN_STUDY

    for name in BUILTIN_STUDY:
        out = scenario.load(name).output
        assert out.animate is not None and out.stills, name


@pytest.mark.parametrize("name", ["stabilised", "sizing"])
def test_stabilised_and_sizing_write_their_animation_and_stills(name: str, tmp_path: Path) -> None:
    from gimbal_rs import scenario

    # 0.3 s and 3 frames: the still at 0 s is the one left within it
    scenario.run_study([scenario.load(name).with_horizon(0.3, frames=3)], tmp_path / "out",
                       progress=None)  # fmt: skip
    d = tmp_path / "out" / name
    with Image.open(d / "animation.gif") as im:
        assert im.n_frames == 3
    _check_png(d / "stills.png")


def test_each_animation_frame_is_rendered_once_for_gif_and_mp4(
    runs: list, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The GIF and the MP4 share each frame's render (they were drawn and rendered once per
    # writer, twice the time of the default study's eight animations).
    pytest.importorskip("imageio_ffmpeg")
    drawn = []
    real = Figure.draw

    def draw(self: Figure, renderer: object) -> None:
        drawn.append(1)
        real(self, renderer)  # type: ignore[arg-type]

    monkeypatch.setattr(Figure, "draw", draw)
    paths = plot.animate(runs[0][1], tmp_path / "a.gif", frames=6, dpi=30, mp4=True)
    assert [p.suffix for p in paths] == [".gif", ".mp4"]
    assert len(drawn) <= 6 + 1  # the frames, and one for the size
