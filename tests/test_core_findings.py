"""Campaign G's open findings on the core (items 6-10, 12 and 13 of campaign_g/FINDINGS.md):
statistics of a result with no successful sample, a text column's summary."""

from __future__ import annotations

import numpy as np
import pytest

import gimbal_rs as g
from gimbal_rs.errors import (
    GimbalError,
    InvalidParameterError,
    NoSuccessError,
)

P = g.GimbalParams()


def _failed_batch() -> g.MonteCarloResult:
    """Two samples that both fail (one step allowed for a 10 ms run)."""
    return g.run_batch(P, [[0, 0.2, 0], [0, 0.3, 0]], t_end=0.01, max_steps=1)


# -- 6. percentiles of a result with no successful sample ---------------------------------------
@pytest.mark.parametrize("make", [lambda: g.monte_carlo(P, 0, t_end=0.01), _failed_batch],
                         ids=["no samples", "all failed"])  # fmt: skip
def test_percentiles_without_a_successful_sample_are_a_typed_error(make) -> None:
    r = make()
    assert not r.ok.any()
    for col in ("camera_jitter_rms", "nfev", "t_final"):
        why = f"no percentiles of '{col}': (none|the result has no)"
        with pytest.raises(NoSuccessError, match=why):
            r.percentiles(col)
    assert r.summary() == {}
    # Still a ValueError (what numpy's empty reductions gave) and a GimbalError.
    assert issubclass(NoSuccessError, ValueError) and issubclass(NoSuccessError, GimbalError)


def test_no_success_message_says_why_the_first_sample_failed() -> None:
    r = _failed_batch()
    with pytest.raises(NoSuccessError, match=r"2 failed, 0 not run; sample 0: .*max_steps"):
        r.percentiles("camera_jitter_rms")


def test_percentiles_of_a_successful_batch_are_finite_and_as_numpy_gives_them() -> None:
    r = g.run_batch(P, [[0, 0.2, 0], [0, 0.3, 0], [0, 0.4, 0]], t_end=0.01)
    v = r["camera_rate_rms"][r.ok]
    np.testing.assert_array_equal(r.percentiles("camera_rate_rms", (10, 50)),
                                  np.percentile(v, [10, 50]))  # fmt: skip


# -- 7. summary of a text column ----------------------------------------------------------------
def test_summary_of_a_text_column_names_it() -> None:
    r = g.run_batch(P, [[0, 0.2, 0]], t_end=0.01)
    for call in (lambda: r.summary(columns=["message"]), lambda: r.percentiles("message")):
        with pytest.raises(InvalidParameterError, match="column 'message' is not numeric"):
            call()
    with pytest.raises(g.UnknownNameError, match="no column 'nope'"):
        r.summary(columns=["nope"])
    assert set(r.summary(columns=["nfev"])) == {"nfev"}
