"""Writing result files: a path checked before anything is written, and the operating system's
refusal turned into :class:`~gimbal_rs.errors.OutputFileError` naming the file and the reason."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import InvalidParameterError, OutputFileError


def output_path(path: object, what: str) -> Path:
    """``path`` as a Path to write ``what`` to, or InvalidParameterError."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise InvalidParameterError(f"{what}: path = {path!r}: expected a file name (str or Path)")
    p = Path(path)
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
