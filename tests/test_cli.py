"""The gimbal-rs command line end to end: the README's main job, list, show, check, failures."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
from PIL import Image

from gimbal_rs import cli, scenario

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
                stem = scenario._slug(v.label)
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
    out, elapsed, _ = study
    missing = [str(p) for p in _promised(out) if not p.is_file()]
    assert not missing
    assert elapsed < 120, f"the default study took {elapsed:.0f} s"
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
    d = np.load(out / "balance" / "data" / "balanced.npz")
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
    assert [ln.split()[0] for ln in lines[:6]] == list(SHIPPED)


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


def test_montecarlo_subcommand_is_optional() -> None:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = set(sub.choices)  # type: ignore[union-attr]
    assert {"run", "list", "show", "check"} <= names
    if importlib.util.find_spec("gimbal_rs.montecarlo_cli") is None:
        assert "montecarlo" not in names
