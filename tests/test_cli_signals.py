"""The command line's output folders under signals and odd targets.

Each signal test runs ``gimbal-rs`` in a subprocess (through ``_CHILD`` below) and signals it at a
chosen moment. To make the moment deterministic without hooks in the product, the child wraps one
internal function before calling ``cli.main``: the wrapper touches a file the test waits for, then
sleeps, then calls the real function:

- ``remove``: ``gimbal_rs.studies.folder._remove`` (deleting a replaced or temporary folder);
- ``plot``: ``gimbal_rs.mcplot.plot_comparison`` (``gimbal-rs montecarlo`` writing its files,
  every sample finished).
"""

from __future__ import annotations

import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gimbal_rs import cli, scenario

_CHILD = r"""
import sys, time
from pathlib import Path
hook, ready, *argv = sys.argv[1:]

def slow(real):
    def wrapper(*a, **k):
        if not Path(ready).exists():
            Path(ready).write_text("now")
            time.sleep(1.5)
        return real(*a, **k)
    return wrapper

if hook == "remove":
    from gimbal_rs.studies import folder
    folder._remove = slow(folder._remove)
elif hook == "plot":
    from gimbal_rs import mcplot
    mcplot.plot_comparison = slow(mcplot.plot_comparison)
from gimbal_rs import cli
sys.exit(cli.main(argv))
"""

QUICK = ["--t-end", "0.05", "-q", "--no-animation"]
MC = ["montecarlo", "mc_balanced_vs_unbalanced", "--n", "2", "-q"]


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".tmp-" in p.name or ".old-" in p.name)


def _long(tmp_path: Path) -> Path:
    """A scenario that runs for minutes (signalled long before it ends)."""
    f = tmp_path / "long.toml"
    f.write_text(scenario.builtin_text("handheld").replace("t_end = 5.0", "t_end = 2000.0")
                 .replace("n_out = 1001", "n_out = 2001"))  # fmt: skip
    return f


def _start(tmp_path: Path, hook: str, *argv: str) -> tuple[subprocess.Popen[str], Path]:
    ready = tmp_path / f"ready-{hook}"
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, hook, str(ready), *argv],
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    return proc, ready


def _wait(proc: subprocess.Popen[str], cond: object, what: str) -> None:
    deadline = time.monotonic() + 120
    while not cond() and proc.poll() is None and time.monotonic() < deadline:  # type: ignore[operator]
        time.sleep(0.02)
    assert cond(), f"the child never reached {what}: {proc.poll()}"  # type: ignore[operator]


def _finish(proc: subprocess.Popen[str]) -> str:
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    return err


def _complete_run(out: Path, names: tuple[str, ...] = ("balance",)) -> None:
    assert (out / "summary.md").is_file() and (out / ".gimbal-rs-out").is_file()
    for n in names:
        assert (out / n / "config.toml").is_file()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_replaced_folder_is_deleted(tmp_path: Path, sig: int) -> None:
    out = tmp_path / "out"
    assert cli.main(["run", "balance", *QUICK, "--out", str(out)]) == 0
    (out / "balance" / "old.txt").write_text("the replaced folder")
    proc, ready = _start(tmp_path, "remove", "run", "balance", *QUICK, "--out", str(out))
    _wait(proc, ready.exists, "the removal of the replaced folder")
    proc.send_signal(sig)
    err = _finish(proc)
    # The new folder was in place: the removal finishes, then the signal's exit status.
    assert proc.returncode == 128 + sig, err
    _complete_run(out)
    assert not (out / "balance" / "old.txt").exists() and _leftovers(tmp_path) == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_second_signal_during_the_clean_up(tmp_path: Path, sig: int) -> None:
    out = tmp_path / "out"
    proc, ready = _start(tmp_path, "remove", "run", str(_long(tmp_path)), "-q", "--out", str(out))
    _wait(proc, lambda: _leftovers(tmp_path), "its temporary folder")
    time.sleep(0.3)  # inside the Rust core by now
    proc.send_signal(sig)
    _wait(proc, ready.exists, "the clean-up")
    proc.send_signal(sig)  # the second one, in quick succession, while it removes the folder
    err = _finish(proc)
    assert proc.returncode == 128 + sig, err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_a_killed_run_is_cleaned_up_by_the_next(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc, _ = _start(tmp_path, "none", "run", str(_long(tmp_path)), "-q", "--out", str(out))
    _wait(proc, lambda: _leftovers(tmp_path), "its temporary folder")
    proc.send_signal(signal.SIGKILL)
    _finish(proc)
    stale = _leftovers(tmp_path)
    assert stale and stale[0].startswith(f".out.tmp-{proc.pid}-")
    # Another run's temporary folder (its process alive) is left alone.
    alive = tmp_path / f".out.tmp-{os.getppid()}-x"
    alive.mkdir()
    assert cli.main(["run", "balance", *QUICK, "--out", str(out)]) == 0
    _complete_run(out)
    assert _leftovers(tmp_path) == [alive.name]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_montecarlo_writes_keeps_every_sample(tmp_path: Path, sig: int) -> None:
    out = tmp_path / "mc"
    proc, ready = _start(tmp_path, "plot", *MC, "--out", str(out))
    _wait(proc, ready.exists, "the writing of its files")
    proc.send_signal(sig)
    err = _finish(proc)
    assert proc.returncode == 128 + sig, err
    files = {p.name for p in out.iterdir()}
    assert {"summary.md", "comparison.png", ".gimbal-rs-out"} <= files
    tables = [p for p in out.iterdir() if p.suffix in (".parquet", ".csv", ".npz")]
    assert len(tables) == 3 and _leftovers(tmp_path) == []
    assert "finishing the output folder first" in err


def test_out_naming_a_symlink_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "disk" / "results"
    real.parent.mkdir()
    link = tmp_path / "out"
    link.symlink_to(real, target_is_directory=True)  # dangling: the folder is made
    args = ["run", "balance", *QUICK, "--out", str(link)]
    assert cli.main(args) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    _complete_run(real)
    (real / "balance" / "old.txt").write_text("replaced")
    assert cli.main(args) == 0  # replaced through the link, the link kept
    assert link.is_symlink() and os.readlink(link) == str(real)
    _complete_run(real)
    assert not (real / "balance" / "old.txt").exists()
    assert _leftovers(tmp_path) == [] and _leftovers(real.parent) == []


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_output_folders_respect_the_umask(tmp_path: Path, mask: int, monkeypatch, capsys) -> None:
    old = os.umask(mask)
    try:
        out = tmp_path / "out"
        assert cli.main(["run", "balance", *QUICK, "--out", str(out)]) == 0
        assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask
        assert stat.S_IMODE((out / "balance").stat().st_mode) == 0o777 & ~mask
        # The folder that keeps finished Monte Carlo samples when writing fails, too.
        from gimbal_rs import mcplot

        def full(*a: object, **k: object) -> None:
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(mcplot, "plot_comparison", full)
        assert cli.main([*MC, "--out", str(tmp_path / "mc")]) == 1
        err = capsys.readouterr().err
        rescued = Path(err.split("saved in ")[1].split("/ (")[0])
        assert stat.S_IMODE(rescued.stat().st_mode) == 0o777 & ~mask
    finally:
        os.umask(old)


def _mount(where: Path) -> bool:
    where.mkdir()
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "none", str(where)],
                          capture_output=True).returncode == 0  # fmt: skip


def test_an_empty_mount_point_is_written_in_place(tmp_path: Path, capsys) -> None:
    mnt = tmp_path / "mnt"
    if not _mount(mnt):
        pytest.skip("needs root and tmpfs mounts")
    try:
        args = ["run", "balance", *QUICK, "--out", str(mnt)]
        assert cli.main(args) == 0
        assert os.path.ismount(mnt)
        _complete_run(mnt)
        assert [p for p in mnt.iterdir() if ".tmp-" in p.name] == []
        # Holding files, it cannot be replaced: refused before anything runs.
        t0 = time.perf_counter()
        assert cli.main(args) == 1
        assert time.perf_counter() - t0 < 30
        err = capsys.readouterr().err
        assert err == (f"gimbal-rs run: error: {mnt}: is a mount point holding files; a mount "
                       "point cannot be replaced atomically: empty it, or choose a folder "
                       "inside it as --out\n")  # fmt: skip
        _complete_run(mnt)
        # A failed run leaves the empty mount point empty.
        for p in list(mnt.iterdir()):
            subprocess.run(["rm", "-rf", str(p)], check=True)
        bad = tmp_path / "bad.toml"
        bad.write_text(scenario.builtin_text("balance").replace('expect = "singular"', ""))
        assert cli.main(["run", str(bad), *QUICK, "--out", str(mnt)]) == 1
        assert list(mnt.iterdir()) == []
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_the_signal_handlers_are_restored(tmp_path: Path, capsys) -> None:
    """In a Python session (run_study, run_config), Ctrl-C works as before once a folder is done,
    written or not."""
    out = tmp_path / "out"
    assert cli.main(["run", "balance", *QUICK, "--out", str(out)]) == 0
    assert cli.main(["run", "nosuch", *QUICK, "--out", str(out)]) == 1
    assert cli.main(["run", "gimbal_lock", *QUICK, "--out", str(out)]) == 1  # refused
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# --- campaign G finding 1: a signal at any moment of gimbal-rs montecarlo -----------------------


@pytest.mark.parametrize("after", [0, 1, 2])
def test_a_signal_landing_in_python_between_designs_keeps_the_finished_ones(
    tmp_path: Path, after: int, monkeypatch
) -> None:
    """Ctrl-C delivered while Python (not the core's poll) runs, just after design ``after``'s
    samples came back: the designs finished before it are written, and the run stops (before,
    the KeyboardInterrupt unwound the folder and every finished sample was lost)."""
    from gimbal_rs import montecarlo as mc
    from gimbal_rs import montecarlo_cli

    cfg = montecarlo_cli.load_config("mc_balanced_vs_unbalanced")
    labels = [d.label for d in cfg.designs]
    real = mc.monte_carlo
    calls: list[str] = []

    def signalled(*a: object, **k: object) -> object:
        r = real(*a, **k)
        calls.append(str(k["label"]))
        if len(calls) == after + 1:
            os.kill(os.getpid(), signal.SIGINT)  # raised at the next bytecode, here
        return r

    monkeypatch.setattr(montecarlo_cli.mc, "monte_carlo", signalled)
    out = tmp_path / "mc"
    with pytest.raises(KeyboardInterrupt):
        montecarlo_cli.run_config(cfg, n=2, out=out, tables="csv")
    kept = labels[:after]
    if not kept:
        assert not out.exists() and _leftovers(tmp_path) == []
        return
    tables = sorted(p.stem for p in out.iterdir() if p.suffix == ".csv")
    assert tables == sorted(montecarlo_cli._slug(x) for x in kept)
    assert (out / "summary.md").is_file() and _leftovers(tmp_path) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _default_sigint() -> None:
    # A job started in the background by a non-interactive shell inherits SIGINT ignored,
    # and a program keeps it so (Python does): campaign G's "SIGINT swallowed, exit 0" runs
    # were such children. The child here gets Ctrl-C as a terminal would deliver it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("twice", [False, True])
def test_sigint_at_many_moments_of_montecarlo(tmp_path: Path, twice: bool) -> None:
    """SIGINT (once, or twice 50 ms apart) at moments spread over a whole run, from the
    interpreter's start to the writing of the files: exit 130 with a complete folder or
    none, never 0 while running, never a hang, never a temporary folder left behind."""
    argv = [sys.executable, "-m", "gimbal_rs", *MC, "--format", "csv"]
    env = dict(os.environ, MPLBACKEND="Agg")
    t0 = time.monotonic()
    seen = set()
    for k, delay in enumerate((0.2, 0.6, 1.0, 1.4, 1.8, 2.4, 3.0)):
        if time.monotonic() - t0 > 25:
            break
        out = tmp_path / f"out{k}"
        proc = subprocess.Popen([*argv, "--out", str(out)], stderr=subprocess.PIPE, text=True,
                                env=env, preexec_fn=_default_sigint)  # fmt: skip
        time.sleep(delay)
        running = proc.poll() is None
        if running:
            proc.send_signal(signal.SIGINT)
            if twice:
                time.sleep(0.05)
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"SIGINT at {delay} s: no exit within 120 s")
        if not running:
            assert proc.returncode == 0, err
            continue
        seen.add(proc.returncode)
        if proc.returncode == -signal.SIGINT:
            # Died of the signal (which a shell reports as 130 too): Python's own Ctrl-C while
            # it imports the package, before gimbal-rs runs, or a second SIGINT once gimbal-rs
            # has finished and restored the default handler; a second one may cut Python's
            # traceback short. No exception but the KeyboardInterrupt is raised: an exception
            # names itself at a line's start, where a traceback's quoted source (which may read
            # "import CancelledError" when the signal lands there) never starts.
            assert "build_parser" not in err and not re.search(r"^[\w.]*Error\b", err, re.M), err
        elif proc.returncode == 0:
            # The signal landed after the run had written its folder and given up its handlers
            # (interpreter shutdown): nothing was lost, so the folder must be complete.
            assert "Traceback" not in err, err
            assert out.is_dir(), f"SIGINT at {delay} s: exit 0 without the output folder: {err}"
        else:
            assert "Traceback" not in err, err
            assert proc.returncode == 130, f"SIGINT at {delay} s: exit {proc.returncode}: {err}"
        if out.exists():
            files = {p.name for p in out.iterdir()}
            assert {"summary.md", ".gimbal-rs-out"} <= files, files
        assert _leftovers(tmp_path) == []
    assert seen, "every run ended before its signal"
