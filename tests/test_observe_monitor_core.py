"""The monitor's pure parts: true time from pose publications, pose instants, link
delays from matched payloads, and which reports without a pose stand for a tick."""

from __future__ import annotations

import pytest

from synform.messages import PoseMsg, Telemetry
from synform.runtime.monitor_process import DelayMatcher, HeldCommands, PoseGroups, TrueClock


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


def test_a_delivery_is_matched_to_its_tx_by_payload_exactly() -> None:
    m = DelayMatcher()
    assert m.tx(b"a", 10.0) == []
    assert m.tx(b"b", 10.1) == []
    assert m.rx("rx/f2/f1", b"b", 10.4) == (pytest.approx(0.3, abs=1e-12), False)
    assert m.rx("rx/f1/leader", b"a", 10.5) == (pytest.approx(0.5, abs=1e-12), False)
    # The same message on a second link (a leader with two followers): its own delay.
    assert m.rx("rx/f3/f1", b"b", 10.2) == (pytest.approx(0.1, abs=1e-12), False)


def test_a_delivery_that_overtook_its_tx_waits_for_it() -> None:
    m = DelayMatcher()
    assert m.rx("rx/f1/leader", b"a", 5.0005) == (None, False)
    assert m.tx(b"a", 5.0) == [("rx/f1/leader", 5.0005, pytest.approx(0.0005, abs=1e-12))]
    assert m.tx(b"a", 6.0) == []  # matched once only


def test_memory_is_bounded_and_a_forgotten_delivery_is_told() -> None:
    m = DelayMatcher(size=2)
    for k in range(3):
        m.tx(bytes([k]), float(k))
    assert m.rx("rx/f1/leader", bytes([0]), 9.0) == (None, False)  # its tx was forgotten
    assert m.rx("rx/f1/leader", b"x", 9.1) == (None, False)
    assert m.rx("rx/f1/leader", b"y", 9.2) == (None, True)  # the oldest waiting one goes
    assert m.rx("rx/f1/leader", bytes([2]), 9.5) == (pytest.approx(7.5), False)


def _report(epoch: int, action: str) -> Telemetry:
    return Telemetry(
        robot="f1", epoch=epoch, step=0, pid=1, t_local_s=0.0, action=action, status="",
        error=None, command=(0.5, 0.0), seq_used=None, ahead_steps=None, idx=None,
        syn_point=False, solve_ms=None, jitter_ms=0.0, pose_rtt_ms=None, tick_ms=0.0,
        deadline_misses=0, skipped_ticks=0, counters={}, cpu_s=0.0, rss_mb=0.0,
    )  # fmt: skip


def test_a_report_without_a_pose_is_a_tick_once_its_agent_has_had_a_pose() -> None:
    """Before its first pose an agent holds no command and sends none; after one, an
    instant without a pose sends the held command again: a tick. A restarted agent (a new
    epoch) starts without one again."""
    held = HeldCommands()
    assert not held.is_tick(_report(1, "no_pose"))
    assert held.is_tick(_report(1, "control"))
    assert held.is_tick(_report(1, "no_pose"))
    assert not held.is_tick(_report(2, "no_pose"))
    assert held.is_tick(_report(2, "brake")) and held.is_tick(_report(2, "no_pose"))
