"""Result and data files: a path checked before anything is written, and the operating system's
refusal turned into :class:`~gimbal_rs.errors.OutputFileError` naming the file and the reason;
config and data files read only when they are regular files of bounded size."""

from __future__ import annotations

import csv
import io
import math
import os
import stat
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidParameterError, OutputFileError


def output_path(path: object, what: str) -> Path:
    """``path`` as a Path to write ``what`` to, or InvalidParameterError."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise InvalidParameterError(f"{what}: path = {path!r}: expected a file name (str or Path)")
    p = Path(path)
    if "\0" in str(p):  # the OS refuses it with a ValueError, not an OSError
        raise InvalidParameterError(f"{what}: path = {str(p)!r}: a file name cannot hold a NUL")
    if p.is_dir():
        raise OutputFileError(f"{what}: {p} is a folder; give a file name inside it")
    return p


@contextmanager
def writing(path: Path, what: str) -> Iterator[Path]:
    """Write ``what`` to ``path`` inside the block; an OSError becomes OutputFileError."""
    try:
        yield path
    except OutputFileError:
        raise
    except OSError as e:
        why = e.strerror or str(e)
        raise OutputFileError(f"{what}: cannot write {path}: {why}") from e


# -- reading data files: regular files of bounded size only --------------------------------------
#: The largest config file (TOML) read, bytes: the shipped ones are a few kB; tables of samples
#: belong in CSV files.
MAX_CONFIG_BYTES = 1 << 20
#: The largest data file (CSV: a spline's table, a recorded hand motion) read, bytes (about half a
#: million rows of seven columns).
MAX_DATA_BYTES = 32 << 20


def _kind(mode: int) -> str:
    for test, what in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):  # fmt: skip
        if test(mode):
            return what
    return "not a regular file"


def read_bounded(path: str | os.PathLike[str], limit: int) -> bytes:
    """The contents of the regular file ``path``, refused (OSError, whose message says why)
    when it is anything else (a folder, a FIFO, a device such as ``/dev/zero``) or holds more
    than ``limit`` bytes. Opening never waits (a FIFO without a writer) and at most ``limit``
    + 1 bytes are read, whatever the file claims."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise OSError(f"{_kind(st.st_mode)}, not a regular file")
        if st.st_size > limit:
            raise OSError(f"{st.st_size} bytes, more than the {limit} a file may hold")
        chunks, n = [], 0
        while n <= limit:
            b = os.read(fd, min(1 << 20, limit + 1 - n))
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > limit:
            raise OSError(f"more than the {limit} bytes a file may hold")
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_text(path: str | os.PathLike[str], limit: int) -> str:
    """:func:`read_bounded` decoded as UTF-8 (UnicodeDecodeError if it is not)."""
    return read_bounded(path, limit).decode("utf-8")


def csv_table(path: Path, columns: Sequence[str]) -> list[NDArray[np.float64]]:
    """The named columns of a CSV data file (a header row, then at least 2 rows of numbers;
    empty rows and rows starting with ``#`` skipped), as float arrays, read with the bounds of
    :func:`read_bounded` (:data:`MAX_DATA_BYTES`). Every problem is an InvalidParameterError
    whose message starts with the file's path (and names the row and column)."""
    try:
        text = read_text(path, MAX_DATA_BYTES)
    except (OSError, UnicodeDecodeError) as e:
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise InvalidParameterError(f"cannot read the CSV file {path}: {why}") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header: list[str] | None = None
    idx: list[int] = []
    data: list[list[float]] = []
    try:
        for r in reader:
            if not r or r[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [h.strip() for h in r]
                for c in columns:
                    if c not in header:
                        raise InvalidParameterError(
                            f"{path}: no column {c!r}; its header names {', '.join(header)}"
                        )
                idx = [header.index(c) for c in columns]
                continue
            row = []
            for j, k in enumerate(idx):
                cell = r[k] if k < len(r) else None
                try:
                    x = float(cell)  # type: ignore[arg-type]
                except (TypeError, ValueError):
                    raise InvalidParameterError(
                        f"{path}, row {reader.line_num}, column {columns[j]!r}: expected a "
                        f"number, found {'nothing' if cell is None else repr(cell[:40])}"
                    ) from None
                if not math.isfinite(x):
                    raise InvalidParameterError(
                        f"{path}, row {reader.line_num}, column {columns[j]!r}: not finite"
                    )
                row.append(x)
            data.append(row)
    except csv.Error as e:
        raise InvalidParameterError(
            f"{path}, line {reader.line_num}: not a CSV table: {e} (a field longer than "
            f"{csv.field_size_limit()} characters, or a malformed quote)"
        ) from None
    if len(data) < 2:
        raise InvalidParameterError(f"{path}: expected a header row and at least 2 rows of numbers")
    a = np.array(data, dtype=np.float64)
    return [np.ascontiguousarray(a[:, j]) for j in range(len(columns))]
