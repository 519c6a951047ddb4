"""A frame count is checked by one rule wherever it is given (a file's [output] frames, the
command line's --frames, Scenario.with_horizon, plot.animate): 2 to MAX_FRAMES, never clamped."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_rs import scenario
from gimbal_rs.errors import InvalidParameterError
from gimbal_rs.studies.objects import MAX_FRAMES


@pytest.mark.parametrize("bad", [-1, 0, 1, MAX_FRAMES + 1, 2.5, True, "3", None])
def test_with_horizon_refuses_what_a_file_refuses(bad: object) -> None:
    sc = scenario.load("release")
    if bad is None:  # None means "keep the file's frames"
        assert sc.with_horizon(frames=None).output.frames == sc.output.frames
        return
    with pytest.raises(InvalidParameterError, match="frames override"):
        sc.with_horizon(frames=bad)  # type: ignore[arg-type]


def test_with_horizon_takes_numpy_integers_and_keeps_them() -> None:
    sc = scenario.load("release").with_horizon(0.2, frames=np.int64(5))
    assert sc.output.frames == 5 and type(sc.output.frames) is int


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "x"])
def test_with_horizon_refuses_a_bad_span(bad: object) -> None:
    with pytest.raises(InvalidParameterError, match="t_end override"):
        scenario.load("release").with_horizon(bad)  # type: ignore[arg-type]
