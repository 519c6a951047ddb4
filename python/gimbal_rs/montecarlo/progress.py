"""A progress bar for long batches."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, cast

from .._validate import callable_as


def reporter(
    progress: object, total: int, label: str
) -> tuple[_Progress | None, Callable[[int, int], object] | None]:
    """A batch's ``progress`` argument as ``(bar, callback)``: True draws a bar (the caller
    closes it), False or None reports nothing, and a callable is checked, before any sample
    runs, to take ``(done, total)`` as the core calls it."""
    if progress is True:
        bar = _Progress(total, label)
        return bar, bar
    if progress is None or progress is False:
        return None, None
    if not callable(progress):
        callable_as("progress", progress, 2, "progress(done, total), or True / False")
    callable_as("progress", progress, 2, "progress(done, total)")
    # callable_as has just checked that progress takes the core's (done, total).
    return None, cast("Callable[[int, int], object]", progress)


class _Progress:
    """tqdm when installed, else one self-overwriting stderr line. Nothing is drawn until the
    core first reports (within its 10 ms poll), so a batch the core refuses (a bad thread
    count, ...) leaves no bar behind."""

    def __init__(self, total: int, label: str, unit: str = "sample"):
        self.total, self.label, self.last, self.unit = total, label, -1, unit
        self.bar: Any = None
        self.t0 = time.time()  # tqdm's clock: its rate counts from the batch's start

    def __call__(self, done: int, total: int | None = None) -> None:
        if self.last < 0:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, desc=self.label, unit=self.unit, leave=True)
                self.bar.start_t = self.bar.last_print_t = self.t0
            except ImportError:
                self.bar = None
        if self.bar is not None:
            self.bar.update(done - max(self.last, 0))
        elif done != self.last:
            pct = 100.0 * done / max(self.total, 1)
            print(
                f"\r{self.label}: {done}/{self.total} {self.unit}s ({pct:.0f}%)",
                end="",
                file=sys.stderr,
                flush=True,
            )
        self.last = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.last >= 0:
            print(file=sys.stderr, flush=True)
