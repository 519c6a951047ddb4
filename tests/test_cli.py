"""The gimbal-rs command line end to end: the README's main job, list, show, check, failures."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
from PIL import Image

from gimbal_rs import cli, montecarlo_cli, scenario
from gimbal_rs.studies import catalog

SHIPPED = scenario.BUILTIN_STUDY


def _promised(out: Path, names: tuple[str, ...] = SHIPPED, *, animate: bool = True) -> list[Path]:
    """Every file a study folder promises, from the scenarios' own [output] tables."""
    files = [out / "summary.md"]
    for n in names:
        sc = scenario.load(n)
        d = out / n
        files.append(d / "config.toml")
        files += [d / f"{k}.png" for k in sc.output.plots]
        if animate and sc.output.animate:
            files.append(d / "animation.gif")
            if sc.output.stills:
                files.append(d / "stills.png")
        for v in sc.variants:
            if v.expect == "ok":
                stem = scenario.slug(v.label)
                files += [d / "data" / f"{stem}.npz", d / "data" / f"{stem}.csv"]
    return files


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float, str]:
    """The README's main-job command, `gimbal-rs run --out DIR`, run once in full."""
    out = tmp_path_factory.mktemp("readme") / "gimbal-rs-out"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "gimbal_rs", "run", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    return out, elapsed, proc.stderr


def test_main_job_writes_every_promised_file(study: tuple[Path, float, str]) -> None:
    out, _, _ = study
    missing = [str(p) for p in _promised(out) if not p.is_file()]
    assert not missing
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".gimbal-rs-out.")]


def test_main_job_progress_one_line_per_variant(study: tuple[Path, float, str]) -> None:
    _, _, stderr = study
    n = sum(len(scenario.load(s).variants) for s in SHIPPED)
    assert sum(1 for line in stderr.splitlines() if line.startswith("[") and "/" in
               line.split("]")[0]) == n  # fmt: skip


def test_main_job_pngs_decode_and_are_not_blank(study: tuple[Path, float, str]) -> None:
    out, _, _ = study
    pngs = sorted(out.rglob("*.png"))
    assert len(pngs) >= 20
    for p in pngs:
        with Image.open(p) as im:
            a = np.asarray(im.convert("RGB"), dtype=np.float64)
        assert a.std() > 5.0, p
        assert len(np.unique(a.reshape(-1, 3)[::7], axis=0)) > 16, p


def test_main_job_gifs_have_many_frames(study: tuple[Path, float, str]) -> None:
    out, _, _ = study
    gifs = sorted(out.rglob("animation.gif"))
    assert len(gifs) == sum(1 for s in SHIPPED if scenario.load(s).output.animate)
    for g in gifs:
        with Image.open(g) as im:
            assert im.n_frames >= 30, g


def test_main_job_summary_and_data(study: tuple[Path, float, str]) -> None:
    out, _, _ = study
    text = (out / "summary.md").read_text()
    for n in SHIPPED:
        assert f"## {n}" in text
    assert "the mass matrix is singular" in text and "SingularMassMatrixError" in text
    assert "period (s)" in text and "peak \\|F_cam\\|" in text
    assert "min lock index" in text
    # The resolved config is a scenario file that loads again.
    for n in SHIPPED:
        again = scenario.load(out / n / "config.toml")
        assert [v.label for v in again.variants] == [v.label for v in scenario.load(n).variants]
    with np.load(out / "balance" / "data" / "balanced.npz") as d:
        assert d["q"].shape == (d["t"].size, 3) and d["F_cam"].shape == (d["t"].size, 3)
    head = (out / "base_push" / "data").glob("*.csv").__next__().read_text().splitlines()[0]
    assert head.startswith("t [s],rho [rad],phi [rad],psi [rad],x [m]")


def test_run_selected_scenarios_and_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(scenario.builtin_text("gimbal_lock").replace('name = "gimbal_lock"',
                                                              'name = "mine"'))  # fmt: skip
    out = tmp_path / "o"
    rc = cli.main(["run", "balance", str(f), "--out", str(out), "--t-end", "0.2",
                   "--frames", "4"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["balance", "mine"]
    with Image.open(out / "mine" / "animation.gif") as im:
        assert im.n_frames == 4
    assert "[balance 1/4] balanced:" in capsys.readouterr().err


def test_run_no_animation(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert cli.main(["run", "handheld", "-o", str(out), "--t-end", "0.1", "--no-animation",
                     "-q"]) == 0  # fmt: skip
    assert not (out / "handheld" / "animation.gif").exists()
    assert (out / "handheld" / "base.png").exists()


def test_list(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines[: len(SHIPPED)]] == list(SHIPPED)


def test_show_prints_loadable_toml(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["show", "release"]) == 0
    text = capsys.readouterr().out
    assert tomllib.loads(text)["name"] == "release"
    assert cli.main(["show", "release", "--resolved"]) == 0
    resolved = tomllib.loads(capsys.readouterr().out)
    assert resolved["angle_unit"] == "rad" and len(resolved["variant"]) == 6


def test_show_unknown_fails(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["show", "relase"]) == 1
    err = capsys.readouterr().err
    assert "no shipped scenario" in err and "did you mean 'release'" in err


def test_check(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["check", *SHIPPED]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text("[time]\nt_end = -1.0\n")
    assert cli.main(["check", str(bad)]) == 1
    assert "bad.toml: time.t_end: expected a time greater than t_start" in capsys.readouterr().err
    # Every file is checked, each error on its own line.
    worse = tmp_path / "worse.toml"
    worse.write_text("[time]\nt_end = 1.0\n[params]\nmc = 0\n")
    assert cli.main(["check", str(bad), "balance", str(worse)]) == 1
    out, err = capsys.readouterr()
    assert out == "balance: ok (4 variants)\n"
    assert [ln.split(": ")[2] for ln in err.splitlines()] == [str(bad), str(worse)]


def test_failed_run_exit_status_and_no_folder(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[time]\nt_end = 0.5\n[params]\nm2 = "heavy"\n')
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "gimbal_rs", "run", "balance", str(bad),
                           "--out", str(out)], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 1
    assert "bad.toml: params.m2: expected a finite number" in proc.stderr
    assert not out.exists()  # validated before anything ran or was written
    assert "[balance" not in proc.stderr


def test_usage_error_exit_status() -> None:
    proc = subprocess.run([sys.executable, "-m", "gimbal_rs", "run", "--t-end", "soon"],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2 and "--t-end" in proc.stderr


def test_console_script_is_installed() -> None:
    exe = shutil.which("gimbal-rs", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("the gimbal-rs console script is not installed in this environment")
    proc = subprocess.run([exe, "list"], capture_output=True, text=True)
    assert proc.returncode == 0 and "balance" in proc.stdout


def test_every_subcommand_is_there() -> None:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == {"run", "list", "show", "check", "montecarlo", "tune"}  # type: ignore[arg-type]
    args = parser.parse_args(["montecarlo", "mc_balanced_vs_unbalanced", "--n", "7"])
    assert args.func is montecarlo_cli._cmd and args.n == 7


# -- Monte Carlo studies in list, show and check ---------------------------------------------------
MC_STUDIES = montecarlo_cli.builtin_names()


def test_list_shows_the_monte_carlo_studies(capsys: pytest.CaptureFixture) -> None:
    assert MC_STUDIES, "a Monte Carlo study is shipped"
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == [*SHIPPED, *MC_STUDIES]
    for n, line in zip(MC_STUDIES, lines[len(SHIPPED):], strict=True):  # fmt: skip
        cfg = montecarlo_cli.load_config(n)
        assert f"{len(cfg.designs)} designs" in line and f"gimbal-rs montecarlo {n}" in line


def test_show_and_check_a_monte_carlo_study(tmp_path: Path, capsys) -> None:
    name = MC_STUDIES[0]
    assert cli.main(["show", name]) == 0
    text = capsys.readouterr().out
    doc = tomllib.loads(text)
    assert doc["name"] == name and doc["design"]
    f = tmp_path / "mine.toml"
    f.write_text(text)
    assert cli.main(["check", name, str(f), "balance"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{name}: ok (Monte Carlo study, {len(doc['design'])} designs)"
    assert out[1].startswith(f"{f}: ok (Monte Carlo study")
    assert out[2] == "balance: ok (4 variants)"
    f.write_text(text.replace("[time]", "[time]\nt_stop = 1"))
    assert cli.main(["check", str(f)]) == 1
    assert "mine.toml: time.t_stop: unknown key" in capsys.readouterr().err
    assert cli.main(["show", name, "--resolved"]) == 1
    assert "--resolved is for scenarios" in capsys.readouterr().err


def test_check_takes_a_continuous_follow_controller_in_a_monte_carlo_study(
    tmp_path: Path, capsys
) -> None:
    # Refused before issue 23 (its follow filter is a state of simulate's ODE): such samples
    # now run in simulate's driver, and the file's check says ok, as its run does.
    text = catalog.builtin_text("mc_stabilised", catalog.MONTECARLO)
    assert 'target = "follow"' in text and "rate = 1000.0" in text
    f = tmp_path / "cont.toml"
    f.write_text(text.replace("rate = 1000.0", 'rate = "continuous"'))
    assert cli.main(["check", str(f)]) == 0
    assert "cont.toml: ok" in capsys.readouterr().out


def test_a_study_name_given_as_a_scenario_says_what_it_is(capsys) -> None:
    name = MC_STUDIES[0]
    assert cli.main(["run", name[:6], "-q"]) == 1
    assert f"({name!r} is a shipped Monte Carlo study)" in capsys.readouterr().err


def test_check_refuses_a_variant_singular_at_its_start(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "pointmass.toml"
    bad.write_text('[time]\nt_end = 1.0\n[params]\nL2a = 0.12\ncamera_offset = [0, 0, 0.10]\n')
    assert cli.main(["check", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{bad}: variant[0] ('pointmass'): the mass matrix is singular" in err
    assert "psi" in err and err.count("\n") == 1


# -- output folders: permissions, signals, atomic Monte Carlo ------------------------------------
def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".tmp-" in p.name or ".old-" in p.name)


def test_unwritable_out_is_one_line_and_exit_1(tmp_path: Path, monkeypatch, capsys) -> None:
    # As root, permission bits do not stop writes: the folder refuses to be written instead.
    import tempfile

    def refuse(*args: object, **kw: object) -> str:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    out = tmp_path / "ro" / "out"
    assert cli.main(["run", "balance", "--out", str(out), "--t-end", "0.05", "-q"]) == 1
    err = capsys.readouterr().err
    assert err == (f"gimbal-rs run: error: {out}: cannot write the output folder here "
                   "(Permission denied); choose another --out\n")  # fmt: skip
    assert not out.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_for_real(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        proc = subprocess.run([sys.executable, "-m", "gimbal_rs", "run", "balance", "--t-end",
                               "0.05", "-q", "--out", str(ro / "out")],
                              capture_output=True, text=True)  # fmt: skip
        assert proc.returncode == 1
        assert "cannot write the output folder here" in proc.stderr
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
        # A read-only study folder from an earlier run is replaced, and nothing is left over.
        ro.chmod(0o755)
        out = ro / "out"
        args = ["run", "balance", "--t-end", "0.05", "-q", "--no-animation", "--out", str(out)]
        assert cli.main(args) == 0
        for p in [out, *out.rglob("*")]:
            if p.is_dir():
                p.chmod(0o555)
        assert cli.main(args) == 0
        assert (out / "summary.md").exists() and _leftovers(ro) == []
    finally:
        for p in [ro, *ro.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)


def test_replacing_a_study_leaves_no_old_folder(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "out"
    args = ["run", "balance", "--t-end", "0.05", "-q", "--no-animation", "--out", str(out)]
    assert cli.main(args) == 0
    (out / "balance" / "data").chmod(0o555)  # read-only parts of the old study
    (out / "stale.txt").write_text("from the first run")
    assert cli.main(args) == 0
    assert not (out / "stale.txt").exists() and _leftovers(tmp_path) == []
    # If the new folder cannot take the old one's place, the old one stays where it was.
    real = os.rename

    def rename(src: object, dst: object) -> None:
        if ".tmp-" in str(src):
            raise PermissionError(13, "Permission denied")
        real(src, dst)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "rename", rename)
    (out / "stale.txt").write_text("from the second run")
    assert cli.main(args) == 1
    assert (out / "stale.txt").read_text() == "from the second run"
    assert _leftovers(tmp_path) == []


def test_sigterm_cleans_up_like_ctrl_c(tmp_path: Path) -> None:
    long = tmp_path / "long.toml"
    long.write_text(scenario.builtin_text("handheld").replace("t_end = 5.0", "t_end = 2000.0")
                    .replace("n_out = 1001", "n_out = 2001"))  # fmt: skip
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "gimbal_rs", "run", str(long), "--out",
                             str(out), "-q"], stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not _leftovers(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _leftovers(tmp_path), "the run started writing"
        time.sleep(0.3)  # inside the Rust core by now
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert not out.exists() and _leftovers(tmp_path) == []


def _mc(out: Path, *extra: str) -> int:
    return cli.main(["montecarlo", "mc_balanced_vs_unbalanced", "--n", "2", "-q",
                     "--out", str(out), *extra])  # fmt: skip


def test_montecarlo_output_is_atomic_and_its_own(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    assert _mc(out, "--seed", "-1") == 1  # fails after loading: nothing is created
    assert "seed" in capsys.readouterr().err
    assert not out.exists() and _leftovers(tmp_path) == []
    assert _mc(out) == 0
    first = sorted(p.name for p in out.iterdir())
    assert {"summary.md", "comparison.png"} <= set(first)
    assert _mc(out) == 0  # its own earlier output is replaced
    assert sorted(p.name for p in out.iterdir()) == first and _leftovers(tmp_path) == []
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    assert _mc(mine) == 1
    assert "not a gimbal-rs output folder" in capsys.readouterr().err
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    study = tmp_path / "study"
    assert cli.main(["run", "balance", "--t-end", "0.05", "-q", "--no-animation", "--out",
                     str(study)]) == 0  # fmt: skip
    assert _mc(study) == 1  # a `gimbal-rs run` folder is not montecarlo's to replace
    assert "output of another command" in capsys.readouterr().err
    assert (study / "summary.md").exists() and (study / "balance").is_dir()


# -- the default install: Monte Carlo without pyarrow, finished samples never lost --------------
@pytest.fixture
def no_mc_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """As on the default install (pip install ., no extras): pyarrow, pandas and Dask absent."""
    for m in ("pyarrow", "pyarrow.parquet", "pandas", "distributed"):
        monkeypatch.setitem(sys.modules, m, None)


def _read_csv(p: Path) -> dict[str, list[str]]:
    import csv

    with p.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return {k: [r[j] for r in rows[1:]] for j, k in enumerate(rows[0])}


def test_montecarlo_runs_on_the_default_install(tmp_path: Path, no_mc_extra, capsys) -> None:
    out = tmp_path / "mc"
    assert _mc(out) == 0, capsys.readouterr().err
    cfg = montecarlo_cli.load_config("mc_balanced_vs_unbalanced")
    ref = montecarlo_cli.run_config(cfg, n=2)
    for d in cfg.designs:
        stem = montecarlo_cli._slug(d.label)
        table = _read_csv(out / f"{stem}.csv")
        r = ref[d.label]
        assert list(table) == list(r.table)
        for k, v in r.table.items():  # every column, to the last bit
            want = [str(x) for x in v.tolist()]
            assert table[k] == want, k
        import json

        meta = json.loads((out / f"{stem}.json").read_text())
        assert meta["seed"] == cfg.seed and meta["label"] == d.label
    assert "Tables (csv" in (out / "summary.md").read_text()
    # npz needs numpy alone too, and keeps the dtypes.
    assert _mc(tmp_path / "npz", "--format", "npz") == 0
    with np.load(tmp_path / "npz" / "balanced.npz") as z:
        np.testing.assert_array_equal(z["camera_jitter_rms"], ref["balanced"]["camera_jitter_rms"])
        assert z["status"].dtype == np.int32 and "message" in z.files


def test_a_format_needing_a_missing_package_is_refused_first(
    tmp_path: Path, no_mc_extra, monkeypatch, capsys
) -> None:
    from gimbal_rs import montecarlo

    def never(*a: object, **k: object) -> None:
        raise AssertionError("a sample ran")

    monkeypatch.setattr(montecarlo, "monte_carlo", never)
    out = tmp_path / "mc"
    assert _mc(out, "--format", "parquet") == 1
    err = capsys.readouterr().err
    assert err == ('gimbal-rs montecarlo: error: parquet tables need pyarrow, which is not '
                   'installed: pip install "gimbal_rs[mc]", or write csv or npz tables '
                   '(--format csv|npz), which need numpy alone\n')  # fmt: skip
    assert _mc(out, "--scheduler", "tcp://127.0.0.1:1") == 1
    assert "--scheduler needs dask.distributed, which is not installed: pip install " in (
        capsys.readouterr().err
    )
    assert not out.exists() and _leftovers(tmp_path) == []


def test_finished_samples_survive_a_failed_write(tmp_path: Path, monkeypatch, capsys) -> None:
    from gimbal_rs import mcplot

    def full(*a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mcplot, "plot_comparison", full)
    out = tmp_path / "mc"
    assert _mc(out) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and "the 6 finished samples are saved in " in err
    rescued = Path(err.split("saved in ")[1].split("/ (")[0])
    assert rescued.parent == tmp_path and rescued.name.startswith("mc.samples-")
    assert not out.exists() and _leftovers(tmp_path) == []
    cfg = montecarlo_cli.load_config("mc_balanced_vs_unbalanced")
    ref = montecarlo_cli.run_config(cfg, n=2)
    for label, r in ref.items():
        with np.load(rescued / f"{montecarlo_cli._slug(label)}.npz") as z:
            np.testing.assert_array_equal(z["camera_jitter_rms"], r["camera_jitter_rms"])


# -- gimbal-rs run never deletes other studies' output unasked ----------------------------------
def test_run_refuses_to_replace_other_studies(tmp_path: Path, capsys) -> None:
    out = tmp_path / "gimbal-rs-out"
    quick = ["--t-end", "0.05", "-q", "--no-animation", "--out", str(out)]
    assert cli.main(["run", "balance", "gimbal_lock", *quick]) == 0
    before = (out / "balance" / "config.toml").stat().st_mtime_ns
    assert cli.main(["run", "balance", *quick]) == 1  # would delete gimbal_lock's output
    err = capsys.readouterr().err
    assert err == (f"gimbal-rs run: error: {out}: holds the output of other studies "
                   "(gimbal_lock) that replacing it would delete; pass --force to replace it "
                   "anyway, or choose another --out\n")  # fmt: skip
    assert (out / "gimbal_lock").is_dir()
    assert (out / "balance" / "config.toml").stat().st_mtime_ns == before
    assert cli.main(["run", "gimbal_lock", "balance", *quick]) == 0  # the same studies: replaced
    assert cli.main(["run", "balance", *quick, "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".gimbal-rs-out", "balance", "summary.md"]
    # The same for Monte Carlo studies: another study's folder is not replaced unasked.
    mc = tmp_path / "mc"
    assert _mc(mc) == 0
    f = tmp_path / "other.toml"
    f.write_text(catalog.builtin_text("mc_balanced_vs_unbalanced", catalog.MONTECARLO)
                 .replace('name = "mc_balanced_vs_unbalanced"', 'name = "other"'))  # fmt: skip
    args = ["montecarlo", str(f), "--n", "2", "-q", "--out", str(mc)]
    assert cli.main(args) == 1
    assert "holds the output of other studies (mc_balanced_vs_unbalanced)" in (
        capsys.readouterr().err
    )
    assert cli.main([*args, "--force"]) == 0


# -- scenario files: angle units and the help text ------------------------------------------------
def test_a_phase_is_an_angle_in_the_files_unit() -> None:
    def base(unit: str, channel: str, prof: str) -> object:
        mode = "force" if channel == "force" else "prescribed"
        return scenario.loads(
            f'angle_unit = "{unit}"\nname = "p"\n[time]\nt_end = 0.2\nn_out = 21\n'
            f'[base]\nmode = "{mode}"\n{channel} = {prof}\n',
            source="p.toml",
        ).variants[0]

    sine = "{kind = 'sine', amplitude = 2, frequency = 1, phase = %s}"
    sines = "{kind = 'sum_of_sines', amplitudes = [2, 1], frequencies = [1, 3], phases = [%s, %s]}"
    for unit, quarter in (("deg", 90), ("rad", np.pi / 2)):
        k = np.pi / 180 if unit == "deg" else 1.0
        v = base(unit, "pitch", sine % quarter)
        assert v.base.pitch(0.0) == pytest.approx(2 * k)  # sin(a quarter turn) = 1
        v = base(unit, "force", sine % quarter)  # a force's phase is an angle too
        assert v.base.force(0.0) == pytest.approx(2.0)
        v = base(unit, "force", sines % (quarter, 2 * quarter))
        assert v.base.force(0.0) == pytest.approx(2.0, abs=1e-12)  # 2 sin(90) + sin(180)
    # The resolved form is in radians, and loads again to the same profile.
    text = ('angle_unit = "deg"\nname = "p"\n[time]\nt_end = 0.2\nn_out = 21\n'
            '[base]\nmode = "force"\nforce = ' + sine % 90 + "\n")  # fmt: skip
    sc = scenario.loads(text, source="p.toml")
    again = scenario.loads(scenario.to_toml(sc.resolved()), source="r.toml")
    assert tomllib.loads(scenario.to_toml(sc.resolved()))["angle_unit"] == "rad"
    for t in (0.0, 0.1, 0.13):
        assert again.variants[0].base.force(t) == pytest.approx(sc.variants[0].base.force(t))


def _accepted(table: str, extra: str = "", inside: str = "") -> list[str]:
    """The keys the loader accepts in ``table``, from its refusal of an unknown one."""
    head = f"[{table}]\n" if table else ""
    if table.startswith("[") or table == "variant":
        head = f"[[{table.strip('[]')}]]\nlabel = 'x'\n"
    grid = "" if table == "time" else "[time]\nt_end = 0.1\nn_out = 11\n"
    text = f'name = "k"\n{grid}{extra}{head}{inside}zzz_unknown = 1\n'
    if not table:  # before the first table
        text = "zzz_unknown = 1\n" + text.replace("zzz_unknown = 1\n", "")
    with pytest.raises(scenario.ScenarioError, match="unknown key") as info:
        scenario.loads(text, source="k.toml")
    listed = str(info.value).split("expected one of: ")[1]
    return [k.strip() for k in re.split(r"[;(]", listed)[0].split(",")]


def test_the_scenario_help_lists_every_key() -> None:
    doc = scenario.__doc__ or ""
    every = doc.split("Every key, table by table::")[1]
    rows = {}
    for line in every.splitlines():
        if line.startswith("    ") and not line.startswith("     "):
            head = line[4:].split("  ")[0]
            rows[head] = line[4 + len(head):]
        elif line.strip() and rows:
            rows[head] += " " + line.strip()
    probes = {
        "top level": ("", ""),
        "[params]": ("params", ""),
        "[torques]": ("torques", ""),
        "[time]": ("time", ""),
        "[solver]": ("solver", ""),
        "[motors]": ("motors", ""),
        "[controller]": ("controller", ""),
        "[controller.noise]": ("controller.noise", ""),
        "[controller.reference]": ("controller.reference", "[controller]\nkind = 'joint'\n"),
        "[controller.direction]": ("controller.direction",
                                   "[controller]\ntarget = 'point'\n"),
        "[output]": ("output", ""),
        "[[variant]]": ("variant", ""),
        "[designer]": ("designer", ""),
        "[designer.holding_map]": ("designer.holding_map", ""),
        "[[designer.hold]]": ("[designer.hold]", ""),
    }  # fmt: skip
    assert "[motors]" in rows and "[controller]" in rows
    for head, (table, extra) in probes.items():
        for k in _accepted(table, extra):
            sub = f"{table.strip('[]')}.{k}" if table else k  # a table of its own has its row
            own = {f"[{sub}]", f"[[{sub}]]"} & set(rows)
            assert own or re.search(rf"\b{re.escape(k)}\b", rows[head]), f"{head}: {k}"
    for head, table, modes in (("[base]", "base", ("fixed", "force", "prescribed")),
                               ("[initial]", "initial", ("given", "equilibrium"))):  # fmt: skip
        for mode in modes:
            for k in _accepted(table, inside=f"mode = '{mode}'\n"):
                assert re.search(rf"\b{re.escape(k)}\b", rows[head]), f"{head} {mode}: {k}"


def test_a_batch_too_large_for_memory_is_one_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    assert _mc(out, "--n", str(10**12)) == 1  # the last --n wins
    err = capsys.readouterr().err
    assert err.startswith("gimbal-rs montecarlo: error: a batch of 1000000000000 samples would ")
    assert err.count("\n") == 1 and not out.exists() and _leftovers(tmp_path) == []


@pytest.mark.parametrize("frames", ["-1", "0", "1", "10000000000", "many"])
def test_frames_out_of_range_are_a_usage_error(frames: str, capsys) -> None:
    from gimbal_rs.studies.objects import MAX_FRAMES

    with pytest.raises(SystemExit) as info:
        cli.main(["run", "balance", "--frames", frames, "-q"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"--frames: expected an integer from 2 to {MAX_FRAMES}, got {frames!r}" in err
