"""Property-based fuzzing of the whole public API against its contract (issue 12).

Every call drawn by ``fuzzing.api`` must end in a typed ``GimbalError`` (or ``MemoryError``), a
failed run (``status = -1`` with a message), or a finite success; never another exception, a
NaN or inf reported as success (in any output: every array and number of a result, its table,
its control arrays, events, dense output, statistics), a hang or a crash. Array arguments come
in every layout and dtype a NumPy user passes, and in the kinds that must be refused (issue
22). The budget is small (a minute or two in all) and derandomised, so a failure here
reproduces on every machine; the case's source text is its reproducer.
``tests/fuzzing/campaign.py`` runs the same strategies for as long as asked, in watched
subprocesses.
"""

from __future__ import annotations

import faulthandler
import signal
from collections.abc import Iterator

import pytest
from fuzzing import api
from hypothesis import HealthCheck, given, settings

#: Examples per family (cheap calls get more). Since the calls draw every array layout and dtype
#: and every output is checked (issue 22), a call costs about a quarter more: the families that
#: draw arrays have a fifth fewer examples, to keep the suite's time.
BUDGET = {
    "simulate": 800,
    "matrix": 950,
    "model": 600,
    "profile": 800,
    "inertia": 400,
    "params": 560,
    "equilibrium": 480,
    "monte_carlo": 200,
    "run_batch": 320,
    "simulate_extreme": 850,
    "forcing_extreme": 800,
    "monte_carlo_extreme": 400,
    "control": 640,
    "control_batch": 400,
    "designer": 640,
    "scenario": 600,
    "plot": 200,
    "results": 400,
    "dense": 400,
}
#: A single call slower than this is a hang (the budgets keep calls to milliseconds).
CALL_SECONDS = 20.0


@pytest.fixture
def alarm() -> Iterator[None]:
    """SIGALRM raises ``api.Hang`` inside a call that runs too long (the core polls signals);
    a call that cannot be interrupted at all is stopped by faulthandler, with a traceback."""

    def on_alarm(signum: int, frame: object) -> None:
        raise api.Hang

    old = signal.signal(signal.SIGALRM, on_alarm)
    faulthandler.dump_traceback_later(600, exit=True)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        faulthandler.cancel_dump_traceback_later()


def _check(src: str) -> None:
    signal.setitimer(signal.ITIMER_REAL, CALL_SECONDS)
    try:
        out = api.run(src)
    except api.Hang:
        pytest.fail(f"hang (> {CALL_SECONDS} s): {src}")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    assert not out.broken, f"{src}\n-> {out.kind}: {out.detail}"


@pytest.mark.parametrize("family", sorted(BUDGET))
def test_public_api_keeps_its_contract(family: str, alarm: None) -> None:
    @settings(max_examples=BUDGET[family], derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck), print_blob=True)  # fmt: skip
    @given(api.CALLS[family])
    def one(src: str) -> None:
        _check(src)

    one()
