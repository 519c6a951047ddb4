"""pytest-benchmark configuration for benches/: run with ``pytest benches/``, never in the tests.

Wall-clock times are recorded, never asserted. Each benchmark stores what run_all.py needs to
build its table in ``benchmark.extra_info``: the method's label, its error against the DOP853
truth (see _problem.py), function evaluations and, for batches, the number of samples.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _problem  # noqa: E402
import alternatives as alt  # noqa: E402


@pytest.fixture(scope="session")
def numba_compile_seconds() -> dict[str, float]:
    """JIT the numba alternatives once per session; the compile time is reported, not timed."""
    pytest.importorskip("numba")
    return alt.compile_numba()


@pytest.fixture(scope="session")
def truth():
    return _problem.truth()
