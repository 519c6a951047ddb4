"""Output folders written atomically, for ``gimbal-rs run`` and ``gimbal-rs montecarlo``.

Everything is written into a temporary folder beside the target (``.NAME.tmp-PID-*``) that is
renamed into place only when all of it succeeded. A failure, Ctrl-C or SIGTERM removes the
temporary folder; an earlier output folder of the same gimbal-rs command (it holds a marker file
naming the studies in it) is replaced only on success, and only if it holds no other studies'
output (unless forced); no other non-empty folder is ever written into.

Signals: the first SIGINT or SIGTERM while a folder is being written stops the work (as
KeyboardInterrupt or ``SystemExit(143)``); from then on, and once the caller calls
:func:`hold_signals` (its results are finished and only need writing), further signals are
held until the folder is complete or removed, so a clean-up or a rename is never cut short; a
held signal is raised when the folder is done. A signal the process was started ignoring (SIGINT
in a job a non-interactive shell starts in the background) stays ignored, as Python leaves it.
Where the first signal lands in Python rather than in the core's polls, ``gimbal-rs
montecarlo`` still writes the designs finished before it. A process killed outright (SIGKILL)
leaves its ``.NAME.tmp-PID-*`` folder behind: the next run for the same target removes it (its
process is gone). A target that is a symbolic link is written through (its target folder is
replaced); an empty mount point is written in place (a mount point cannot be renamed); folders
are created with the permissions the umask gives, like ``mkdir``.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import shutil
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from ..errors import GimbalError

__all__ = ["MARKER", "atomic_folder", "check_target", "hold_signals", "make_temp_dir"]

#: The file that marks a folder as written by gimbal-rs (and so replaceable).
MARKER = ".gimbal-rs-out"
_STUDY = "study: "


def _unwritable(path: Path, e: OSError | None = None) -> GimbalError:
    why = f" ({e.strerror or e})" if e is not None else ""
    return GimbalError(f"{path}: cannot write the output folder here{why}; choose another --out")


def _marker(out: Path) -> str | None:
    try:
        return (out / MARKER).read_text("utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def _held_studies(out: Path, mark: str) -> set[str]:
    """The studies an output folder holds: named in its marker, or (a marker of an older
    gimbal-rs, which named none) its sub-folders, one per scenario."""
    named = {ln[len(_STUDY) :] for ln in mark.splitlines() if ln.startswith(_STUDY)}
    if named:
        return named
    return {p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")}


def _mountpoints() -> set[str]:
    """Every mount point of this process (Linux: bind mounts too, which ismount misses)."""
    try:
        lines = Path("/proc/self/mountinfo").read_text("utf-8").splitlines()
    except OSError:
        return set()
    octal = re.compile(r"\\([0-7]{3})")
    return {octal.sub(lambda m: chr(int(m.group(1), 8)), ln.split()[4]) for ln in lines
            if len(ln.split()) > 4}  # fmt: skip


def _is_mount(p: Path) -> bool:
    return os.path.ismount(p) or str(p) in _mountpoints()


def _entries(out: Path) -> list[Path]:
    """The entries of ``out``, without the temporary folders of gimbal-rs runs writing in place."""
    return [p for p in out.iterdir() if not _OURS.match(p.name)]


def check_target(
    out: Path,
    *,
    overwrite: bool,
    marker_text: str,
    studies: Sequence[str] | None = None,
    force: bool = False,
) -> None:
    """Refuse, before anything runs: a target that is a file; a non-empty folder not written by
    the same gimbal-rs command (its marker's first line is ``marker_text``'s); an earlier output
    folder without ``overwrite``, or (unless ``force``) one that holds the output of studies not
    among ``studies``; a non-empty mount point (it cannot be replaced); a place that cannot be
    written."""
    if out.exists():
        if not out.is_dir():
            raise GimbalError(f"{out}: exists and is not a folder; choose another --out")
        _clean_stale(out, inside=True)
        mark = _marker(out)
        ours = mark is not None and mark.partition("\n")[0] == marker_text.partition("\n")[0]
        if not ours and _entries(out):
            what = (
                f"holds the output of another command ({mark.strip()})"
                if mark is not None
                else "is not a gimbal-rs output folder"
            )
            raise GimbalError(f"{out}: exists, is not empty and {what}; choose another --out")
        if ours and mark is not None:
            if not overwrite:
                raise GimbalError(f"{out}: exists; pass overwrite (--force) to replace it")
            others = sorted(_held_studies(out, mark) - set(studies or ()))
            if studies is not None and others and not force:
                raise GimbalError(
                    f"{out}: holds the output of other studies ({', '.join(others)}) that "
                    "replacing it would delete; pass --force to replace it anyway, or choose "
                    "another --out"
                )
        if _is_mount(out) and _entries(out):
            raise GimbalError(
                f"{out}: is a mount point holding files; a mount point cannot be replaced "
                "atomically: empty it, or choose a folder inside it as --out"
            )
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _unwritable(out, PermissionError(13, os.strerror(13)))


def _umask() -> int:
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def make_temp_dir(prefix: str, parent: Path) -> Path:
    """A new folder ``parent/PREFIX<random>`` with the permissions ``mkdir`` would give it
    (the umask's), not ``tempfile.mkdtemp``'s owner-only 0700."""
    d = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(d, 0o777 & ~_umask())
    return d


#: The name of a temporary or replaced folder of a gimbal-rs run: ``.NAME.tmp-PID-*`` or
#: ``.NAME.old-PID-*``.
_OURS = re.compile(r"^\.(?P<name>.*)\.(?P<kind>tmp|old)-(?P<pid>[0-9]+)-[^/]*$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. EPERM: it exists
        return True
    return True


def _clean_stale(out: Path, *, inside: bool = False) -> None:
    """Remove the temporary folders of earlier runs for ``out`` whose process is gone (killed
    outright), beside it or (``inside``: written in place into a mount point) in it; a replaced
    folder whose run died before the new one took its place is put back."""
    where = out if inside else out.parent
    try:
        found = [(m, where / m.group(0)) for m in map(_OURS.match, os.listdir(where)) if m]
    except OSError:
        return
    for m, p in found:
        pid = int(m.group("pid"))
        if (not inside and m.group("name") != out.name) or pid == os.getpid() or _alive(pid):
            continue
        try:
            if p.is_symlink() or not p.is_dir() or p.lstat().st_uid != os.getuid():
                continue
            if m.group("kind") == "old" and not inside and not os.path.lexists(out):
                os.rename(p, out)
                continue
        except OSError:
            continue
        _remove(p)


class _Signals:
    """SIGINT and SIGTERM while an output folder is written (main thread, default handlers
    only): the first one raises (KeyboardInterrupt, ``SystemExit(128 + signum)``) and makes the
    rest of the block critical; in a critical phase a signal is held instead and raised when the
    folder is complete (never while an exception is already on its way)."""

    def __init__(self) -> None:
        self.critical = False
        self.held: int | None = None
        self.previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        defaults = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
        for sig, default in defaults.items():
            if signal.getsignal(sig) is default:
                self.previous[sig] = default
                signal.signal(sig, self.handler)

    def restore(self) -> None:
        for sig, h in self.previous.items():
            signal.signal(sig, h)
        self.previous.clear()

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self.critical:
            if self.held is None:
                self.held = signum
                print(
                    f"gimbal-rs: {signal.Signals(signum).name} received; finishing the output "
                    "folder first",
                    file=sys.stderr,
                    flush=True,
                )
            return
        self.critical = True
        raise _exception(signum)

    def raise_held(self) -> None:
        if self.held is not None:
            raise _exception(self.held)


def _exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum)


_active: list[_Signals] = []


def hold_signals() -> None:
    """From now until the output folder being written is complete, hold SIGINT and SIGTERM
    (the results are finished: writing them is not to be cut short); a held signal is raised
    once the folder is in place. Outside :func:`atomic_folder`, does nothing."""
    if _active:
        _active[-1].critical = True


@contextmanager
def atomic_folder(
    out_dir: str | os.PathLike[str],
    *,
    overwrite: bool = True,
    marker_text: str = "written by gimbal-rs\n",
    studies: Sequence[str] | None = None,
    force: bool = False,
) -> Iterator[Path]:
    """A temporary folder to write into, renamed to ``out_dir`` when the block succeeds.

    The target is checked first (:func:`check_target`). On any exception (and on SIGINT or
    SIGTERM, which raise inside the block, see the module docs) the temporary folder is
    removed. An OSError while writing becomes a one-line GimbalError naming the folder. The
    marker written holds ``marker_text`` and one ``study: NAME`` line per name in ``studies``.
    """
    out = Path(out_dir).absolute()
    if out.is_symlink():  # write through the link: its target is the folder replaced
        out = Path(os.path.realpath(out))
    _clean_stale(out)
    check_target(out, overwrite=overwrite, marker_text=marker_text, studies=studies, force=force)
    in_place = out.is_dir() and _is_mount(out)  # empty (check_target): written inside
    guard = _Signals()
    _active.append(guard)
    try:
        guard.install()  # inside the try: a signal meanwhile still restores the handlers
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = make_temp_dir(f".{out.name}.tmp-{os.getpid()}-", out if in_place else out.parent)
        except OSError as e:
            raise _unwritable(out, e) from None
        try:
            yield tmp
            guard.critical = True
            mark = marker_text + "".join(f"{_STUDY}{s}\n" for s in studies or ())
            (tmp / MARKER).write_text(mark, "utf-8")
            if in_place:  # the marker last: the folder is complete once it is there
                for p in sorted(tmp.iterdir(), key=lambda p: p.name == MARKER):
                    os.rename(p, out / p.name)
                os.rmdir(tmp)
            else:
                _replace(tmp, out)
        except OSError as e:
            guard.critical = True
            _remove(tmp)
            if in_place:
                for p in _entries(out):
                    _remove(p)
            if e.errno in (errno.EBUSY, errno.EXDEV):
                raise GimbalError(
                    f"{out}: cannot be replaced ({e.strerror}): a mount point or a folder in "
                    "use; choose another --out"
                ) from None
            raise GimbalError(f"{out}: writing the output failed: {e}") from None
        except BaseException:
            guard.critical = True
            _remove(tmp)
            if in_place:
                for p in _entries(out):
                    _remove(p)
            raise
    finally:
        _active.remove(guard)
        guard.restore()
    guard.raise_held()


def _replace(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out``; an existing ``out`` is first renamed aside (in the same folder,
    which needs no write permission on ``out`` itself) and removed once ``tmp`` is in place."""
    if not out.exists():
        os.rename(tmp, out)
        return
    old = out.parent / f".{out.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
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
    """Remove a file or a folder tree that gimbal-rs wrote, read-only parts included."""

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

    if path.is_symlink() or (path.exists() and not path.is_dir()):
        try:
            path.unlink()
        except OSError:
            pass
        return
    if not path.exists():
        return
    if sys.version_info >= (3, 12):
        shutil.rmtree(path, onexc=retry)
    else:  # pragma: no cover - Python < 3.12
        shutil.rmtree(path, onerror=retry)
