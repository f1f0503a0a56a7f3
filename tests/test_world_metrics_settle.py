"""The settle metrics on hand-made error series."""

from __future__ import annotations

import numpy as np

from synform.sim_world.metrics import max_error_after_settle_m, settle_time_s

T = np.arange(0.0, 10.0, 0.1)


def test_the_largest_error_after_first_settling_counts_a_later_excursion() -> None:
    err = np.where(T < 3.0, 2.0, 0.01)
    err[60:65] = 0.25  # a burst at 6 s pushes the follower out of its band and back
    assert max_error_after_settle_m(err, 0.1) == 0.25
    assert settle_time_s(T, err, 0.1) == T[65]


def test_it_is_none_for_a_follower_that_never_settled() -> None:
    assert max_error_after_settle_m(np.full(T.size, 0.5), 0.1) is None


def test_a_follower_settled_from_the_start_reports_its_largest_error() -> None:
    err = 0.05 + 0.01 * np.sin(T)
    assert max_error_after_settle_m(err, 0.1) == float(err.max())
