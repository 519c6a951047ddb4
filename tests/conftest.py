"""Shared fixtures for the pytest suite."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator

import pytest


@contextlib.contextmanager
def _ctrl_c_during(first: float = 0.2, every: float = 0.2, limit: int = 100) -> Iterator[None]:
    """Press Ctrl-C (SIGINT to this process) while the block runs, until Python handles one.

    The handler raises KeyboardInterrupt exactly once, then ignores stray repeats, so that a
    second signal cannot land in the code that reports the first. It is installed whatever the
    runner inherited: a shell that starts a job in the background (as CI may) sets SIGINT to
    'ignore', and Python then keeps it ignored. Signals are re-sent because under load the first
    may arrive before the code under test is running.
    """
    handled = threading.Event()

    def handler(signum: int, frame: object) -> None:
        if not handled.is_set():
            handled.set()
            raise KeyboardInterrupt

    def press() -> None:
        if handled.wait(first):
            return
        for _ in range(limit):
            os.kill(os.getpid(), signal.SIGINT)
            if handled.wait(every):
                return

    old = signal.signal(signal.SIGINT, handler)
    presser = threading.Thread(target=press, daemon=True)
    presser.start()
    try:
        yield
    finally:
        handled.set()
        presser.join()
        signal.signal(signal.SIGINT, old)


@pytest.fixture
def ctrl_c_during():
    """Context manager: Ctrl-C arrives while its block runs (see ``_ctrl_c_during``)."""
    return _ctrl_c_during
