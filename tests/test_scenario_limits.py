"""Config and data files that would exhaust the machine are refused, quickly, with the project's
typed file error (ScenarioError) naming the file and the key: deeply dotted keys, too many
tables, files too large, and data files that are not regular files (/dev/zero, a FIFO, a folder).

The cases that could hang or eat memory run ``gimbal-rs check`` in a subprocess with a timeout
and an address-space limit, so a regression fails the test instead of stalling the machine.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from gimbal_rs import _files, montecarlo_cli, scenario
from gimbal_rs.studies import catalog, schema
from gimbal_rs.studies.schema import ScenarioError

MINIMAL = 'name = "mini"\n[time]\nt_end = 0.2\nn_out = 21\n'
SPLINE = (
    '[base]\nmode = "prescribed"\n'
    'pitch = {{ kind = "spline", file = "{f}", column = "pitch" }}\n'
)


def _limited() -> None:  # in the child: at most 2 GB of address space
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


def _check(*files: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gimbal_rs", "check", *map(str, files)],
                          capture_output=True, text=True, timeout=60,
                          preexec_fn=_limited)  # fmt: skip


def _one_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert proc.returncode == 1, proc.stderr
    err = proc.stderr
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, f"{n!r} not in {err!r}"
    return err


def test_a_deeply_dotted_key_is_refused_before_parsing(tmp_path: Path) -> None:
    f = tmp_path / "deep.toml"
    f.write_text(MINIMAL + "[params]\n" + ".".join(["a"] * 3000) + " = 1\n")
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError) as info:
            scenario.load(f)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    assert msg.startswith(f"{f}: line 6: the dotted key 'a.a.a.a"), msg
    assert f"more than {schema.MAX_DEPTH} parts" in msg
    assert peak < 20e6, f"{peak / 1e6:.0f} MB to refuse a {f.stat().st_size} B file"
    # As a header, inside an inline table, or quoted: the same rule.
    for text in ("[" + ".".join(["b"] * 40) + "]\n", "x = {" + ".".join(["c"] * 40) + " = 1}\n",
                 ".".join(['"q"'] * 40) + " = 1\n"):  # fmt: skip
        with pytest.raises(ScenarioError, match=r"f\.toml: line 1: the dotted key .* parts"):
            scenario.loads(text, source="f.toml")
    # Dots in strings, comments and numbers are not keys.
    dots = ".".join(["d"] * 100)
    sc = scenario.loads(f'description = "{dots}"  # {dots}\n' + MINIMAL.replace('"mini"', '"m"'))
    assert sc.description == dots


def test_too_many_tables_are_refused(tmp_path: Path) -> None:
    text = MINIMAL + "".join(f'[[variant]]\nlabel = "v{i}"\n' for i in range(schema.MAX_TABLES))
    with pytest.raises(ScenarioError, match=rf"many\.toml: variant.*more than {schema.MAX_TABLES} "
                       "tables in one file"):  # fmt: skip
        scenario.loads(text, source="many.toml")


def test_a_config_file_too_large_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "huge.toml"
    with f.open("w") as fh:  # sparse: nothing is written to disk
        fh.truncate(_files.MAX_CONFIG_BYTES + 1)
    with pytest.raises(ScenarioError, match=r"huge\.toml: cannot read the file: .* bytes, more "
                       rf"than the {_files.MAX_CONFIG_BYTES} a file may hold"):  # fmt: skip
        scenario.load(f)
    with pytest.raises(ScenarioError, match=r"s\.toml: .* characters, more than the"):
        scenario.loads(" " * (_files.MAX_CONFIG_BYTES + 1), source="s.toml")


@pytest.mark.parametrize("kind", ["dev-zero", "fifo", "folder", "sparse"])
def test_a_spline_file_that_is_not_a_bounded_regular_file(tmp_path: Path, kind: str) -> None:
    data = tmp_path / "hand.csv"
    if kind == "dev-zero":
        data = Path("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(data)  # no writer: opening it for reading would wait forever
    elif kind == "folder":
        data.mkdir()
    else:
        with data.open("w") as fh:
            fh.write("t,pitch\n")
            fh.truncate(_files.MAX_DATA_BYTES + 1)
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL + SPLINE.format(f=data))
    why = {"dev-zero": "a character device, not a regular file",
           "fifo": "a named pipe (FIFO), not a regular file",
           "folder": "a folder, not a regular file",
           "sparse": f"more than the {_files.MAX_DATA_BYTES} a file may hold"}[kind]  # fmt: skip
    _one_error(_check(f), f"{f}: base.pitch.file: cannot read the CSV file {data}: ", why)


def test_a_recorded_motion_that_is_not_a_regular_file(tmp_path: Path) -> None:
    text = catalog.builtin_text("mc_balanced_vs_unbalanced", catalog.MONTECARLO)
    fifo = tmp_path / "motion.csv"
    os.mkfifo(fifo)
    for path, why in (("/dev/zero", "a character device"), (fifo, "a named pipe (FIFO)")):
        f = tmp_path / "mc.toml"
        f.write_text(text.replace("[disturbance]", f'[disturbance]\nrecorded = "{path}"', 1))
        _one_error(_check(f), f"{f}: disturbance.recorded: cannot read the CSV file {path}: ",
                   why)  # fmt: skip


def test_a_recorded_motion_file_still_plays(tmp_path: Path) -> None:
    rows = ["t,px,py,pz,roll,pitch,yaw", "# degrees"]
    rows += [f"{t / 10},0,0,0,0,{t},0" for t in range(11)]
    (tmp_path / "motion.csv").write_text("\n".join(rows) + "\n")
    text = catalog.builtin_text("mc_balanced_vs_unbalanced", catalog.MONTECARLO)
    cfg = montecarlo_cli.loads(
        text.replace("[disturbance]", '[disturbance]\nrecorded = "motion.csv"\n'
                     'angle_unit = "deg"', 1),
        source="mc.toml", base_dir=tmp_path)  # fmt: skip
    pitch = cfg.disturbance.recorded[4]
    assert pitch(0.5) == pytest.approx(5 * 3.141592653589793 / 180)


def test_a_fifo_as_the_config_file(tmp_path: Path) -> None:
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    _one_error(_check(fifo), f"{fifo}: cannot read the file: a named pipe (FIFO), not a regular")


def test_a_csv_field_too_long(tmp_path: Path) -> None:
    data = tmp_path / "hand.csv"
    data.write_text("t,pitch\n0,0\n0.1,0\n0.2," + "1" * 200_000 + "\n")
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL + SPLINE.format(f=data.name))
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert msg.startswith(f"{f}: base.pitch.file: {data}, line 4: not a CSV table: "), msg
    assert "field larger than field limit (131072)" in msg


def test_the_limits_are_documented() -> None:
    doc = scenario.__doc__ or ""
    for limit in (f"{schema.MAX_DEPTH}", f"{schema.MAX_TABLES:,}",
                  f"{_files.MAX_CONFIG_BYTES >> 20} MiB", f"{_files.MAX_DATA_BYTES >> 20} MiB"):
        assert limit in doc, limit  # fmt: skip
