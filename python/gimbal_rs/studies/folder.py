"""Output folders written atomically, for ``gimbal-rs run`` and ``gimbal-rs montecarlo``.

Everything is written into a temporary folder beside the target (``.NAME.tmp-*``) that is renamed
into place only when all of it succeeded. A failure, Ctrl-C or SIGTERM removes the temporary
folder; an earlier output folder of gimbal-rs (it holds a marker file) is replaced only on
success, and no other non-empty folder is ever written into.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import GimbalError

__all__ = ["MARKER", "atomic_folder", "check_target"]

#: The file that marks a folder as written by gimbal-rs (and so replaceable).
MARKER = ".gimbal-rs-out"


def _unwritable(path: Path, e: OSError | None = None) -> GimbalError:
    why = f" ({e.strerror or e})" if e is not None else ""
    return GimbalError(f"{path}: cannot write the output folder here{why}; choose another --out")


def _marker(out: Path) -> str | None:
    try:
        return (out / MARKER).read_text("utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def check_target(out: Path, *, overwrite: bool, marker_text: str) -> None:
    """Refuse a target that is a file, a non-empty folder not written by the same gimbal-rs
    command (its marker holds ``marker_text``), an earlier output folder without ``overwrite``,
    or a place that cannot be written (checked before anything runs)."""
    if out.exists():
        if not out.is_dir():
            raise GimbalError(f"{out}: exists and is not a folder; choose another --out")
        mark = _marker(out)
        ours = mark == marker_text
        if not ours and any(out.iterdir()):
            what = (
                f"holds the output of another command ({mark.strip()})"
                if mark is not None
                else "is not a gimbal-rs output folder"
            )
            raise GimbalError(f"{out}: exists, is not empty and {what}; choose another --out")
        if ours and not overwrite:
            raise GimbalError(f"{out}: exists; pass overwrite (--force) to replace it")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _unwritable(out, PermissionError(13, os.strerror(13)))


@contextmanager
def atomic_folder(out_dir: str | os.PathLike[str], *, overwrite: bool = True,
                  marker_text: str = "written by gimbal-rs\n") -> Iterator[Path]:  # fmt: skip
    """A temporary folder to write into, renamed to ``out_dir`` when the block succeeds.

    On any exception (and on SIGTERM, which raises ``SystemExit(143)`` inside the block when it
    runs in the main thread with the default SIGTERM handler) the temporary folder is removed.
    An OSError while writing becomes a one-line GimbalError naming the folder.
    """
    out = Path(out_dir).absolute()
    check_target(out, overwrite=overwrite, marker_text=marker_text)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    except OSError as e:
        raise _unwritable(out, e) from None
    try:
        with _sigterm_exits():
            yield tmp
            (tmp / MARKER).write_text(marker_text, "utf-8")
            _replace(tmp, out)
    except OSError as e:
        _remove(tmp)
        raise GimbalError(f"{out}: writing the output failed: {e}") from None
    except BaseException:
        _remove(tmp)
        raise


def _replace(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out``; an existing ``out`` is first renamed aside (in the same folder,
    which needs no write permission on ``out`` itself) and removed once ``tmp`` is in place."""
    if not out.exists():
        os.rename(tmp, out)
        return
    old = out.parent / f".{out.name}.old-{secrets.token_hex(4)}"
    os.rename(out, old)
    try:
        os.rename(tmp, out)
    except BaseException:
        os.rename(old, out)
        raise
    _remove(old)
    if old.exists():
        print(f"gimbal-rs: could not remove the replaced folder {old}", file=sys.stderr)


def _remove(path: Path) -> None:
    """Remove a folder tree that gimbal-rs wrote, read-only parts included."""

    def retry(func: Callable[..., Any], p: str, *_: object) -> None:
        try:
            parent = os.path.dirname(p)
            os.chmod(parent, os.stat(parent).st_mode | stat.S_IRWXU)
            if os.path.isdir(p) and not os.path.islink(p):
                os.chmod(p, os.stat(p).st_mode | stat.S_IRWXU)
                shutil.rmtree(p, ignore_errors=True)
            else:
                func(p)
        except OSError:
            pass

    if not path.exists():
        return
    if sys.version_info >= (3, 12):
        shutil.rmtree(path, onexc=retry)
    else:  # pragma: no cover - Python < 3.12
        shutil.rmtree(path, onerror=retry)


@contextmanager
def _sigterm_exits() -> Iterator[None]:
    """While the block runs, SIGTERM raises SystemExit(143) (so the block's clean-up runs, as
    for Ctrl-C); only in the main thread, and only if nobody installed a SIGTERM handler."""
    active = (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    )
    if active:

        def terminate(signum: int, frame: object) -> None:
            raise SystemExit(128 + signum)

        signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        if active:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
