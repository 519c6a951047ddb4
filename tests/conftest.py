"""Shared fixtures for the pytest suite."""

from __future__ import annotations

import signal

import pytest


@pytest.fixture
def sigint_raises():
    """Make SIGINT raise KeyboardInterrupt for the test, whatever the runner inherited.

    A shell that starts a job in the background (as CI may) sets SIGINT to 'ignore', and Python
    then keeps it ignored: a test that sends itself SIGINT would see nothing happen.
    """
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
