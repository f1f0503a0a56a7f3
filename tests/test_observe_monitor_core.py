"""The monitor's pure parts: true time from pose publications, and pose instants."""

from __future__ import annotations

import pytest

from synform.messages import PoseMsg
from synform.runtime.monitor_process import PoseGroups, TrueClock


def test_true_clock_takes_the_least_delayed_publication() -> None:
    clock = TrueClock(window=10)
    assert clock.true_time(5.0) is None
    offset = 100.0
    for k, latency in enumerate([0.004, 0.0005, 0.020, 0.001]):
        clock.observe(0.1 * k, offset + 0.1 * k + latency)
    assert clock.offset_s == pytest.approx(offset + 0.0005)
    assert clock.true_time(offset + 2.0) == pytest.approx(2.0 - 0.0005)


def test_true_clock_follows_drift_and_a_new_run() -> None:
    clock = TrueClock(window=3)
    for k in range(10):  # this host's clock runs 1 % fast: the window keeps up
        clock.observe(float(k), 1.01 * k)
    assert clock.true_time(1.01 * 9) == pytest.approx(9.0, abs=0.03)
    clock.observe(0.0, 50.0)  # true time went back: a new run, a new offset
    assert clock.true_time(51.0) == pytest.approx(1.0)


def _pose(rid: str, t: float) -> PoseMsg:
    return PoseMsg(rid, 1.0, 2.0, 0.5, t)


def test_pose_groups_complete_an_instant_with_every_robot() -> None:
    g = PoseGroups(frozenset({"a", "b"}))
    assert g.add(_pose("a", 0.1)) == []
    assert g.add(_pose("b", 0.1)) == [(0.1, {"a": (1.0, 2.0, 0.5), "b": (1.0, 2.0, 0.5)})]
    assert g.flush() == []


def test_pose_groups_let_a_later_instant_close_an_incomplete_one() -> None:
    g = PoseGroups(frozenset({"a", "b"}))
    g.add(_pose("a", 0.1))  # b's pose of 0.1 was dropped (poses are droppable)
    assert g.add(_pose("a", 0.2)) == [(0.1, {"a": (1.0, 2.0, 0.5)})]
    assert g.flush() == [(0.2, {"a": (1.0, 2.0, 0.5)})]
