"""Monte Carlo batches: reproducibility (threads, ranges, a Dask cluster), interruption, failure
isolation, statistics against numpy recomputations, what each statistic means and its units,
tables and files, config errors."""

from __future__ import annotations

import re
import threading

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs import montecarlo as mc
from gimbal_rs import montecarlo_cli
from gimbal_rs.equilibrium import equilibrium
from gimbal_rs.errors import InvalidParameterError

BAL = g.GimbalParams.balanced()
SHORT = {"t_end": 0.5, "seed": 7}


def _same(a: mc.MonteCarloResult, b: mc.MonteCarloResult, rows=slice(None)) -> None:
    for k, v in a.table.items():
        w = b.table[k]
        if v.dtype.kind == "O":
            assert list(v[rows]) == list(w), k
        else:
            np.testing.assert_array_equal(v[rows], w, err_msg=k)


def test_one_and_two_threads_give_identical_results():
    vary = {"mc": mc.normal(0.8, 0.05)}
    a = mc.monte_carlo(BAL, 6, threads=1, vary=vary, **SHORT)
    b = mc.monte_carlo(BAL, 6, threads=2, vary=vary, chunk_size=4, **SHORT)
    _same(a, b)
    assert a.ok.all() and np.all(a["camera_deviation_max"] > 0)
    assert len(set(a["param.mc"])) == 6


def test_sample_i_does_not_depend_on_n_or_start():
    full = mc.monte_carlo(BAL, 5, **SHORT)
    part = mc.monte_carlo(BAL, 2, start=3, **SHORT)
    _same(full, part, rows=slice(3, 5))
    np.testing.assert_array_equal(part["sample"], [3, 4])
    other = mc.monte_carlo(BAL, 2, start=3, t_end=0.5, seed=8)
    assert not np.array_equal(other["camera_deviation_max"], part["camera_deviation_max"])


def test_common_random_numbers_across_designs():
    # The hand motion of sample i is the same for every design: the handle statistics agree.
    a = mc.monte_carlo(BAL, 3, **SHORT)
    b = mc.monte_carlo(g.GimbalParams(), 3, **SHORT)
    np.testing.assert_array_equal(a["handle_rotation_max"], b["handle_rotation_max"])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore:.*Port .* is already in use.*:UserWarning")
def test_dask_local_cluster_gives_the_local_results():
    distributed = pytest.importorskip("distributed")
    local = mc.monte_carlo(BAL, 8, threads=1, **SHORT)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            remote = mc.monte_carlo(BAL, 8, client=client, chunk_size=3, **SHORT)
    _same(local, remote)


def test_progress_callback_interrupt_keeps_finished_samples():
    calls = []

    def stop(done, total):
        calls.append(done)
        raise KeyboardInterrupt

    with pytest.raises(mc.MonteCarloInterrupted) as exc:
        mc.monte_carlo(BAL, 300, t_end=2.0, seed=3, threads=1, progress=stop)
    r = exc.value.result
    assert r.interrupted and len(r) == 300 and calls
    st = r["status"]
    assert set(np.unique(st)) <= {0, mc.STATUS["not_run"]}
    assert (st == mc.STATUS["not_run"]).any()
    done = np.flatnonzero(st == 0)
    if done.size:  # the finished ones are exactly those of an uninterrupted run
        k = int(done[-1]) + 1
        full = mc.monte_carlo(BAL, k, t_end=2.0, seed=3)
        np.testing.assert_array_equal(
            full["camera_deviation_max"][done], r["camera_deviation_max"][done]
        )


def test_sigint_stops_a_batch(ctrl_c_during):
    if threading.current_thread() is not threading.main_thread():  # pragma: no cover
        pytest.skip("signals are delivered to the main thread")
    with pytest.raises(mc.MonteCarloInterrupted) as exc, ctrl_c_during():
        mc.monte_carlo(BAL, 100_000, t_end=5.0, seed=1)
    r = exc.value.result
    assert (r["status"] == mc.STATUS["not_run"]).sum() > 0
    assert set(np.unique(r["status"])) <= {0, mc.STATUS["not_run"]}


def test_a_singular_sample_is_recorded_and_the_others_go_on():
    # The report's balanced point-mass camera (no inertia about psi) in about half the samples.
    pm = g.GimbalParams(L2a=0.12, camera_offset=[0.0, 0.0, 0.10])
    r = mc.monte_carlo(pm, 10, vary={"camera_offset[0]": mc.choice([0.0, 0.03])}, **SHORT)
    bad = r["param.camera_offset[0]"] == 0.0
    assert bad.any() and (~bad).any()
    assert np.all(r["status"][bad] == mc.STATUS["model_error"])
    assert all("psi" in r["message"][i] for i in np.flatnonzero(bad))
    assert np.all(r["status"][~bad] == 0)
    assert set(r.failed) == set(r["sample"][bad].tolist())
    assert np.all(np.isnan(r["camera_deviation_max"][bad]))


def test_a_force_pulse_sample_is_the_run_simulate_makes():
    # The lanes restart at the pulse's edges as simulate does: the same steps, the same bits.
    base = g.ForceDrivenBase(force=g.profiles.pulse(0.2, 0.01, 10.0))
    te = np.linspace(0.0, 0.5, 51)
    q0 = np.array([[0.1, 0.2, 0.0, 0.0], [0.0, 0.3, 0.1, 0.0]])
    r = mc.run_batch(BAL, q0, base=base, t_end=0.5, t_eval=te, trajectories=True)
    assert r.ok.all() and r.trajectories is not None
    col = {n: k for k, n in enumerate(r.trajectory_names)}
    for i in range(2):
        s = g.simulate(BAL, q0[i], np.zeros(4), (0.0, 0.5), base=base, t_eval=te)
        assert (r["nfev"][i], r["n_accepted"][i]) == (s.nfev, s.n_accepted)
        tr = r.trajectories[i]
        np.testing.assert_array_equal(tr[:, [col["rho"], col["phi"], col["psi"]]], s.q[:, :3])
        # The camera force reads the force's value: at the pulse's edges, the value after.
        np.testing.assert_array_equal(
            tr[:, [col["F_cam_x"], col["F_cam_y"], col["F_cam_z"]]], s.F_cam
        )


def test_statistics_match_numpy_recomputation_from_trajectories():
    te = np.linspace(0.0, 1.0, 401)
    r = mc.monte_carlo(
        g.GimbalParams(), 3, seed=2, t_end=1.0, t_eval=te, stats_at="t_eval", trajectories=True
    )
    assert r.trajectories is not None and r.trajectories.shape == (3, te.size, 16)
    col = {n: k for k, n in enumerate(r.trajectory_names)}
    for i in range(3):
        tr = r.trajectories[i]
        d = tr[:, [col["d_x"], col["d_y"], col["d_z"]]]
        dev = np.arccos(np.clip(d @ d[0], -1.0, 1.0)).max()
        np.testing.assert_allclose(r["camera_deviation_max"][i], dev, atol=1e-7)
        q = tr[:, :3]
        for k, a in enumerate(("rho", "phi", "psi")):
            np.testing.assert_allclose(
                r[f"excursion_{a}"][i], np.abs(q[:, k] - q[0, k]).max(), rtol=1e-12, atol=1e-15
            )
        f = tr[:, [col["F_cam_x"], col["F_cam_y"], col["F_cam_z"]]]
        np.testing.assert_allclose(r["f_cam_peak"][i], np.linalg.norm(f, axis=1).max(), rtol=1e-12)
        np.testing.assert_allclose(
            r["lock_index_min"][i], np.abs(np.sin(q[:, 1])).min(), rtol=1e-12
        )
        w = tr[:, [col["w_x"], col["w_y"], col["w_z"]]]
        w2 = (w**2).sum(axis=1)
        rms = np.sqrt(np.sum(0.5 * (w2[1:] + w2[:-1]) * np.diff(te)) / (te[-1] - te[0]))
        np.testing.assert_allclose(r["camera_rate_rms"][i], rms, rtol=1e-12)
        np.testing.assert_allclose(r["q0_phi"][i], q[0, 1])
        jit = _jitter(te, d)
        np.testing.assert_allclose(r["camera_jitter_max"][i], jit.max(), rtol=1e-9, atol=1e-12)
        jrms = np.sqrt(np.sum(0.5 * (jit[1:] ** 2 + jit[:-1] ** 2) * np.diff(te)) / te[-1])
        np.testing.assert_allclose(r["camera_jitter_rms"][i], jrms, rtol=1e-9, atol=1e-12)
    # Statistics at the accepted steps see the same motion (peaks within a few per cent).
    s = mc.monte_carlo(g.GimbalParams(), 3, seed=2, t_end=1.0)
    np.testing.assert_allclose(s["f_cam_peak"], r["f_cam_peak"], rtol=0.03)
    np.testing.assert_array_equal(s["nfev"], r["nfev"])


def _jitter(t, d, tau=0.5):
    """The angle between d(t) and its first-order low-passed drift (time constant tau), the
    drift updated once per interval as the core does."""
    slow = d[0].copy()
    out = np.zeros(len(t))
    for k in range(1, len(t)):
        h = t[k] - t[k - 1]
        slow += h / (h + tau) * (d[k] - slow)
        slow /= np.linalg.norm(slow)
        out[k] = np.arctan2(np.linalg.norm(np.cross(d[k], slow)), d[k] @ slow)
    return out


def _tilting_hand(t_end, pitch):
    """A recorded hand motion: the handle pitches by ``pitch(t)`` (rad), nothing else."""
    t = np.linspace(0.0, t_end, 401)
    rows = np.zeros((t.size, 7))
    rows[:, 0], rows[:, 5] = t, pitch(t)
    return mc.DisturbanceModel(components=(), recorded=mc.recorded_motion(rows))


def test_jitter_leaves_out_the_slow_drift():
    # The handle tilts slowly by 20 degrees, and the lens with it: the direction changes by
    # about as much, but there is next to no shake in it. A quick 2 degree shake of the same
    # handle is all jitter.
    params = g.GimbalParams.balanced(damping=[0.05] * 3)
    kw = {"t_end": 8.0, "seed": 5}
    slow = mc.monte_carlo(
        params,
        1,
        disturbance=_tilting_hand(8.0, lambda t: np.radians(10) * (1 - np.cos(np.pi * t / 8))),
        **kw,
    )
    shake = mc.monte_carlo(
        params,
        1,
        disturbance=_tilting_hand(8.0, lambda t: np.radians(2) * np.sin(2 * np.pi * 3 * t)),
        **kw,
    )
    assert slow.ok.all() and shake.ok.all()
    assert slow["camera_deviation_max"][0] > np.radians(15.0)
    assert slow["camera_jitter_max"][0] < 0.15 * slow["camera_deviation_max"][0]
    assert shake["camera_jitter_max"][0] > 0.5 * shake["camera_deviation_max"][0]
    for r in (slow, shake):
        assert 0 < r["camera_jitter_rms"][0] <= r["camera_jitter_max"][0]


def test_every_statistic_says_what_it_measures_and_its_units():
    assert set(mc.METRICS) == set(g._core.MC_STAT_NAMES) | {"rotation_transmission"}
    assert mc.HEADLINE[0] == "camera_jitter_rms" and set(mc.HEADLINE) <= set(mc.METRICS)
    for m in mc.METRICS.values():
        assert m.means and m.label
        if m.unit in ("rad", "rad/s"):
            assert m.shown == m.unit.replace("rad", "deg") and m.factor == 180.0 / np.pi
        else:
            assert m.factor == 1.0
    table = mc.metrics_markdown(["camera_jitter_rms", "f_cam_peak"])
    assert "| `camera_jitter_rms` | deg (rad) |" in table and "| `f_cam_peak` | N |" in table
    # Three cells in every row: a bar in a text (|sin phi|) is escaped, labels have none.
    for line in mc.metrics_markdown().splitlines():
        assert len(re.findall(r"(?<!\\)\|", line)) == 4, line
    assert not any("|" in m.label for m in mc.METRICS.values())
    r = mc.monte_carlo(BAL, 3, **SHORT)
    np.testing.assert_allclose(
        r["rotation_transmission"], r["camera_rotation_max"] / r["handle_rotation_max"]
    )
    si, shown = r.summary(), r.summary(shown=True)
    assert list(si) == [c for c in mc.METRICS if c in r.columns]
    for c in ("camera_jitter_rms", "camera_rate_rms", "excursion_phi"):
        assert shown[c]["p50"] == pytest.approx(np.degrees(si[c]["p50"]), rel=1e-12)
    assert shown["f_cam_peak"] == si["f_cam_peak"]


def test_default_start_is_the_equilibrium_and_no_shake_means_no_motion():
    r = mc.monte_carlo(g.GimbalParams(), 2, disturbance=mc.DisturbanceModel.none(), **SHORT)
    q = equilibrium(g.GimbalParams())
    np.testing.assert_allclose(r["q0_phi"], q[1], atol=1e-9)
    assert np.all(r["camera_deviation_max"] < 1e-8)
    assert np.all(r["camera_jitter_max"] < 1e-8)


def test_given_states_batch_and_release_conserves_energy():
    q0 = np.array([[0.3, 0.5, 0.2], [0.1, 0.9, -1.0]])
    r = mc.run_batch(g.GimbalParams(), q0, t_end=1.0, rtol=1e-9, atol=1e-12)
    assert r.ok.all()
    assert np.all(r["energy_change_max"] < 1e-6) and np.all(r["excursion_phi"] > 0.05)
    np.testing.assert_array_equal(r["q0_phi"], q0[:, 1])
    bad = g.GimbalParams(L2a=0.12, camera_offset=[0.0, 0.0, 0.10])
    r2 = mc.run_batch([g.GimbalParams(), bad], q0, t_end=0.2)
    assert list(r2["status"]) == [0, mc.STATUS["model_error"]]


def test_tables_parquet_and_pandas(tmp_path):
    pytest.importorskip("pyarrow")
    r = mc.monte_carlo(BAL, 4, vary={"damping[1]": mc.uniform(0.001, 0.003)}, **SHORT)
    p = r.save_parquet(tmp_path / "r.parquet")
    back = mc.load_parquet(p)
    _same(r, back)
    import pyarrow.parquet as pq

    schema = pq.read_schema(p)
    assert schema.field("camera_jitter_rms").metadata == {b"unit": b"rad"}
    assert schema.field("f_cam_peak").metadata == {b"unit": b"N"}
    assert back.meta["seed"] == 7 and back.meta["vary"]["damping[1]"]["dist"] == "uniform"
    df = r.to_pandas()
    assert list(df.columns) == list(r.columns) and len(df) == 4
    s = r.to_structured()
    np.testing.assert_array_equal(s["camera_deviation_max"], r["camera_deviation_max"])
    summ = r.summary()
    assert summ["f_cam_peak"]["p50"] > 0


def test_recorded_motion_table_plays_through_splines(tmp_path):
    t = np.linspace(0.0, 1.0, 51)
    rows = np.stack([t, 0 * t, 0 * t, 0.01 * np.sin(4 * t), 0 * t, 3.0 * np.sin(2 * t), 0 * t], 1)
    path = tmp_path / "motion.csv"
    np.savetxt(path, rows, delimiter=",", header="t,px,py,pz,roll,pitch,yaw", comments="")
    rec = mc.recorded_motion(path, angle_unit="deg")
    d = mc.DisturbanceModel(components=(), recorded=rec)
    r = mc.monte_carlo(BAL, 2, disturbance=d, t_end=1.0)
    assert r.ok.all()
    np.testing.assert_allclose(r["handle_rotation_max"], np.deg2rad(3.0 * np.sin(2.0)), rtol=1e-3)
    assert r["handle_rotation_max"][0] == r["handle_rotation_max"][1]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"vary": {"mass": mc.fixed(1.0)}}, "unknown parameter 'mass'"),
        ({"vary": {"mc": {"dist": "gamma", "k": 1}}}, "unknown distribution 'gamma'"),
        ({"vary": {"mc": {"dist": "uniform", "low": 2, "high": 1}}}, "low <= high"),
        ({"vary": {"mc": {"dist": "normal", "mean": 1}}}, "missing"),
        ({"t_end": -1.0}, "t_end"),
        ({"stats_at": "t_eval"}, "t_eval"),
        ({"trajectories": True}, "t_eval"),
        ({"initial": "rest"}, "Initial"),
        ({"engine": "gpu"}, "expected 'lanes' or 'scalar'"),
    ],
)
def test_config_errors_are_clear(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        mc.monte_carlo(BAL, 2, **kwargs)


def test_lanes_and_scalar_engine_agree():
    """The SIMD lanes (default) and the one-at-a-time engine integrate the same equations with
    the same step control: on a damped hand shake (not chaotic over 1 s) every statistic agrees
    to the tolerance, whichever lanes the samples shared."""
    kw = {"t_end": 1.0, "seed": 3, "vary": {"mc": mc.uniform(0.6, 1.0)}, "damping": 0.01}
    lanes = mc.monte_carlo(BAL, 19, **kw)
    scalar = mc.monte_carlo(BAL, 19, engine="scalar", **kw)
    assert lanes.meta["engine"] == "lanes" and scalar.meta["engine"] == "scalar"
    assert lanes.meta["lane_isa"] in ("avx512f", "avx2", "portable")
    assert lanes.ok.all() and scalar.ok.all()
    for name in g._core.MC_STAT_NAMES:
        np.testing.assert_allclose(lanes[name], scalar[name], rtol=1e-5, atol=1e-8, err_msg=name)
    # A sample's result does not depend on its neighbours in the lanes.
    one = mc.monte_carlo(BAL, 1, start=11, **kw)
    _same(lanes, one, rows=slice(11, 12))


def test_component_errors_are_clear():
    with pytest.raises(InvalidParameterError, match="channels"):
        mc.Component("x", ("surge",), mc.fixed(1.0))
    with pytest.raises(InvalidParameterError, match="band"):
        mc.Component("x", ("px",), mc.fixed(1.0), band=(5.0, 2.0))
    with pytest.raises(InvalidParameterError, match="fundamental"):
        mc.Component("x", ("px",), mc.fixed(1.0), kind="harmonics")
    with pytest.raises(InvalidParameterError, match="no component"):
        mc.DisturbanceModel().without("sneeze")


def test_study_file_errors_name_the_key():
    ok = '[[design]]\nlabel = "a"\n'
    assert montecarlo_cli.loads(ok).designs[0].label == "a"
    for text, match in [
        ("seed = 1\n", "design"),
        (ok + "[time]\nt_stop = 3\n", "unknown key"),
        (ok + "[disturbance.tremor]\nband = [9, 3]\n", "disturbance.tremor"),
        (ok + "[disturbance.sneeze]\nband = [9, 12]\n", "new component needs"),
        (ok + "[vary]\nmc = {dist = 'normal', mean = 1, sd = -1}\n", "vary.mc"),
        ('[[design]]\nparams = {preset = "wobbly"}\n', "preset"),
        ("[[design\n", "TOML"),
    ]:
        with pytest.raises(InvalidParameterError, match=match):
            montecarlo_cli.loads(text)


def test_shipped_study_runs_from_the_command_line(tmp_path):
    from gimbal_rs import cli

    cfg = montecarlo_cli.load_config("mc_balanced_vs_unbalanced")
    labels = ["balanced", "nose-heavy 15 mm", "point masses (report)"]
    assert [d.label for d in cfg.designs] == labels
    # The balanced and the nose-heavy design are the same bodies; only the camera moves.
    bal, nose, pm = cfg.designs
    assert bal.params == nose.params and bal.params.to_dict() != pm.params.to_dict()
    assert bal.vary["camera_offset[0]"].args == (0.0, 0.002)
    assert nose.vary["camera_offset[0]"].args == (0.015, 0.002)
    assert np.all(np.asarray(pm.params.Ic) == 0)
    out = tmp_path / "mc"
    code = cli.main(
        ["montecarlo", "mc_balanced_vs_unbalanced", "--n", "3", "--out", str(out), "-q"]
    )
    assert code == 0
    assert {p.name for p in out.iterdir()} >= {
        "balanced.parquet",
        "nose-heavy_15_mm.parquet",
        "point_masses__report_.parquet",
        "comparison.png",
        "summary.md",
    }
    text = (out / "summary.md").read_text()
    head = next(line for line in text.splitlines() if line.startswith("| design"))
    assert "camera jitter, RMS (deg)" in head and "rad" not in head
    # The table shows degrees: the balanced design's median jitter, read back from its file.
    row = next(line for line in text.splitlines() if line.startswith("| balanced |"))
    p50 = float(row.split("|")[3].split("/")[1])
    bal = mc.load_parquet(out / "balanced.parquet")
    assert p50 == pytest.approx(np.degrees(np.median(bal["camera_jitter_rms"])), rel=1e-3)
    assert "low-pass of time constant 0.5 s" in text
    assert len(mc.load_parquet(out / "balanced.parquet")) == 3
    assert cli.main(["montecarlo", "no_such_study", "-q"]) == 1


def test_layout_status_channels_and_hand_model_come_from_the_core():
    from gimbal_rs import _core
    from gimbal_rs.montecarlo.layout import param_index

    assert mc.STATUS == _core.MC_STATUS and mc.CHANNELS == tuple(_core.BASE_CHANNELS)
    p = g.GimbalParams.balanced().replace(damping=(0.1, 0.2, 0.3), camera_offset=(0.01, 0.0, 0.1))
    flat = p.to_array()
    assert flat.size == _core.PARAM_LEN
    for name, off, shape in _core.PARAM_LAYOUT:
        k = int(np.prod(shape))
        np.testing.assert_array_equal(flat[off : off + k], np.ravel(getattr(p, name)), err_msg=name)
        if shape:
            assert f"{name}[{k}]" in g.params.PARAM_LAYOUT
    assert (param_index("Ic[2,2]"), param_index("damping.phi"), param_index("mc")) == (41, 43, 3)
    core = _core.mc_default_components()
    comps = mc.DisturbanceModel.default().components
    assert [c.name for c in comps] == [c["name"] for c in core]
    assert [c.amplitude.spec() for c in comps] == [tuple(c["amplitude"]) for c in core]


def test_a_study_is_checked_by_the_core_before_any_sample_runs(monkeypatch):
    from gimbal_rs import _core

    def no_batch(*args, **kwargs):
        raise AssertionError("a batch ran")

    monkeypatch.setattr(_core, "mc_study", no_batch)
    with pytest.raises(InvalidParameterError, match="first_step"):
        mc.monte_carlo(BAL, 4, t_end=0.5, first_step=1.0)


@pytest.mark.parametrize(
    "law",
    [10**400, {"dist": "normal", "mean": 10**400, "sd": 1.0}, {"dist": "uniform", "low": 0,
                                                               "high": -(10**400)}],
)  # fmt: skip
def test_a_number_beyond_double_range_in_a_law_is_an_invalid_parameter(law):
    with pytest.raises(InvalidParameterError, match="vary.mc"):
        mc.monte_carlo(BAL, 2, vary={"mc": law}, t_end=0.1)


@pytest.mark.parametrize("kw", [{"n": 10**400}, {"n": 2, "start": 10**400}, {"n": -1}])
def test_a_sample_range_beyond_64_bits_is_an_invalid_parameter(kw):
    with pytest.raises(InvalidParameterError, match="n|start"):
        mc.monte_carlo(BAL, t_end=0.1, **kw)


def test_comparison_figure_puts_designs_decades_apart_on_a_log_axis():
    # Motors on against off: one design's jitter ~100x the other's; on a linear axis the first
    # would be a spike at zero. A statistic in [0, 1] that reaches zero stays linear.
    import dataclasses

    from gimbal_rs import mcplot

    res = g.monte_carlo(g.GimbalParams.balanced(), 8, seed=3, t_end=0.5)
    loud = dataclasses.replace(
        res, table={**res.table, "camera_jitter_rms": res.table["camera_jitter_rms"] * 1000.0}
    )
    lock = {**res.table, "lock_index_min": np.linspace(0.0, 1.0, len(res))}
    fig = mcplot.plot_comparison(
        {"on": dataclasses.replace(res, table=lock), "off": loud},
        ["camera_jitter_rms", "lock_index_min"],
    )
    assert fig.axes[0].get_xscale() == "log"
    assert fig.axes[1].get_xscale() == "linear"


@pytest.mark.parametrize(
    "base",
    [
        g.FixedBase(),
        g.PrescribedBase(roll=g.profiles.sine(0.05, 3.0), pz=g.profiles.sine(0.01, 2.0)),
        g.ForceDrivenBase(force=g.profiles.pulse(0.2, 0.01, 10.0)),
    ],
)
def test_a_dop853_batch_sample_is_the_run_simulate_makes(base):
    """method="DOP853" in the lanes: each sample takes simulate(method="DOP853")'s steps (its
    dense output between them for t_eval, 3 more evaluations per such step) to the bit."""
    k = base.n_coords
    te = np.linspace(0.0, 0.5, 37)
    q0 = np.array([[0.1, 0.2, 0.0, 0.0], [0.0, 0.9, 0.1, 0.0], [0.4, 0.5, -0.3, 0.0]])[:, :k]
    qd0 = np.array([[0.0, 0.5, -0.2, 0.1]] * 3)[:, :k]
    kw = {"rtol": 1e-8, "atol": 1e-11, "method": "DOP853"}
    r = mc.run_batch(BAL, q0, qd0, base=base, t_end=0.5, t_eval=te, trajectories=True, **kw)
    assert r.ok.all() and r.trajectories is not None
    col = {n: j for j, n in enumerate(r.trajectory_names)}
    names = ["rho", "phi", "psi"]
    for i in range(len(q0)):
        s = g.simulate(BAL, q0[i], qd0[i], (0.0, 0.5), base=base, t_eval=te, **kw)
        assert s.method == "DOP853" and s.status == r["status"][i] == 0
        counts = (r["nfev"][i], r["n_accepted"][i], r["n_rejected"][i])
        assert counts == (s.nfev, s.n_accepted, s.n_rejected)
        tr = r.trajectories[i]
        np.testing.assert_array_equal(tr[:, [col[n] for n in names]], s.q[:, :3])
        np.testing.assert_array_equal(tr[:, [col[n + "_dot"] for n in names]], s.qd[:, :3])
        np.testing.assert_array_equal(
            tr[:, [col["F_cam_x"], col["F_cam_y"], col["F_cam_z"]]], s.F_cam
        )


def test_a_dop853_study_gives_the_statistics_of_rk45_with_fewer_evaluations():
    kw = {"t_end": 1.0, "seed": 3, "vary": {"mc": mc.uniform(0.6, 1.0)}, "damping": 0.01,
          "rtol": 1e-10, "atol": 1e-13, "t_eval": np.linspace(0.0, 1.0, 201),
          "stats_at": "t_eval"}  # fmt: skip
    dop = mc.monte_carlo(BAL, 11, method="DOP853", **kw)
    rk = mc.monte_carlo(BAL, 11, **kw)
    assert dop.meta["method"] == "DOP853" and rk.meta["method"] == "RK45"
    assert dop.ok.all() and rk.ok.all()
    # Both converged: every statistic at the same output times agrees to the tolerance.
    for name in g._core.MC_STAT_NAMES:
        np.testing.assert_allclose(dop[name], rk[name], rtol=1e-6, atol=1e-9, err_msg=name)
    # Far longer steps, and fewer evaluations even with 3 more per step holding an output time.
    assert np.all(3 * dop["n_accepted"] < rk["n_accepted"]), (dop["n_accepted"], rk["n_accepted"])
    assert np.all(dop["nfev"] < rk["nfev"])
    # A sample does not depend on its neighbours in the lanes, nor on the engine.
    _same(dop, mc.monte_carlo(BAL, 1, start=4, method="DOP853", **kw), rows=slice(4, 5))
    _same(dop, mc.monte_carlo(BAL, 11, method="DOP853", engine="scalar", **kw))
    with pytest.raises(InvalidParameterError, match="method"):
        mc.monte_carlo(BAL, 2, method="RK23", **SHORT)


def test_study_files_take_the_method():
    ok = '[[design]]\nlabel = "a"\n'
    cfg = montecarlo_cli.loads(ok + '[solver]\nmethod = "DOP853"\n')
    assert cfg.options["method"] == "DOP853"
    assert "method" not in montecarlo_cli.loads(ok).options
    with pytest.raises(InvalidParameterError, match="solver.method"):
        montecarlo_cli.loads(ok + '[solver]\nmethod = "LSODA"\n')
