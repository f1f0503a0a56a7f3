"""The validity judgement (sim_world/validity.py) on synthetic runs: each bound breaks at
just above its value and not at it, in the window where it happened."""

from __future__ import annotations

import dataclasses

import pytest

from synform import wire
from synform.messages import Telemetry
from synform.sim_world.records import TickRecord
from synform.sim_world.validity import (
    MIN_EVENTS,
    Bounds,
    Span,
    down_intervals,
    judge,
    verdict_line,
    windows,
)

PERIOD = 0.1
DURATION = 10.0
BOUNDS = Bounds.for_period(PERIOD)


def _row(rid: str, step: int, action: str = "control", jitter: float = 0.5) -> TickRecord:
    t = step * PERIOD + 0.003
    return TickRecord(rid, step, t, t, 0, 0, 0, 0.5, 0.0, None, None, None, action, "fresh",
                      None, None, None, False, None, None, jitter)  # fmt: skip


def _tel(rid: str, step: int, misses: int) -> Telemetry:
    return Telemetry(
        robot=rid, epoch=1, step=step, pid=1, t_local_s=0.0, action="control", status="",
        error=None, command=(0.5, 0.0), seq_used=None, ahead_steps=None, idx=None,
        syn_point=False, solve_ms=None, jitter_ms=0.0, pose_rtt_ms=None, tick_ms=0.0,
        deadline_misses=misses, skipped_ticks=0, counters={}, cpu_s=0.0, rss_mb=0.0,
    )  # fmt: skip


def _fleet(n: int) -> dict[str, list[TickRecord]]:
    steps = round(DURATION / PERIOD)
    return {f"r{i}": [_row(f"r{i}", k) for k in range(steps)] for i in range(n)}


def _judge(
    ticks: dict[str, list[TickRecord]],
    telemetry: dict[str, list[Telemetry]] | None = None,
    down: dict[str, list[tuple[float, float]]] | None = None,
    **spans: list[Span],
) -> dict:
    ws = windows(DURATION, PERIOD, ticks, telemetry or {}, down or {}, BOUNDS, **spans)
    return judge(ws, BOUNDS)


def _mark(ticks: dict, count: int, **change: object) -> None:
    """Change ``count`` rows of the window 4–6 s, spread over the robots."""
    rids = list(ticks)
    for j in range(count):
        rows = ticks[rids[j % len(rids)]]
        k = 41 + j // len(rids)
        rows[k] = dataclasses.replace(rows[k], **change)


def test_a_clean_run_is_valid() -> None:
    v = _judge(_fleet(3))
    assert v["valid"] and v["reasons"] == [] and v["affected_fraction"] == 0.0
    assert v["window_s"] == 2.0
    assert verdict_line(v, 3).startswith("run valid")


def test_instants_without_their_pose_break_above_the_bound() -> None:
    ticks = _fleet(20)  # 400 instants per window: 1 % is 4
    _mark(ticks, 4, action="no_pose")
    assert _judge(ticks)["valid"]
    _mark(ticks, 5, action="no_pose")
    v = _judge(ticks)
    assert not v["valid"]
    (r,) = v["reasons"]
    assert r["what"] == "instants without their pose"
    assert (r["from_s"], r["to_s"], r["bound"]) == (4.0, 6.0, 0.01)
    assert r["measured"] == pytest.approx(5 / 400)
    assert v["affected_fraction"] == pytest.approx(0.2)


def test_a_small_fleet_needs_a_few_events_not_one() -> None:
    ticks = _fleet(3)  # 60 instants per window: one is 1.7 %, above 1 %, but chance
    _mark(ticks, MIN_EVENTS - 1, action="no_pose")
    assert _judge(ticks)["valid"]
    _mark(ticks, MIN_EVENTS, action="no_pose")
    assert not _judge(ticks)["valid"]


def test_unrecorded_instants_count_unless_the_agent_was_gone() -> None:
    ticks = _fleet(3)
    del ticks["r0"][41:46]  # five steps the world never saw
    v = _judge(ticks)
    assert [(r["what"], r["from_s"]) for r in v["reasons"]] == [
        ("instants without their pose", 4.0)
    ]
    assert v["reasons"][0]["measured"] == pytest.approx(5 / 60)
    # Gone from 4.05 s; its token back at 4.25 s, its first instant at 4.6 s: a restart.
    events = [{"t_s": 4.05, "event": "robot_lost", "robot": "r0"},
              {"t_s": 4.25, "event": "robot_alive", "robot": "r0"}]  # fmt: skip
    assert _judge(ticks, down=down_intervals(events, DURATION))["valid"]


def test_an_agent_that_never_reported_missed_every_instant() -> None:
    ticks = _fleet(3)
    ticks["r2"] = []
    v = _judge(ticks)
    assert not v["valid"] and v["affected_fraction"] == 1.0
    (r,) = v["reasons"]  # consecutive windows merge into one reason
    assert (r["from_s"], r["to_s"]) == (0.0, 10.0)
    assert r["measured"] == pytest.approx(1 / 3, abs=0.02)


def test_late_wakeups_break_above_a_tenth_of_a_period() -> None:
    ticks = _fleet(20)
    _mark(ticks, 40, jitter_ms=10.0)  # at the bound: not late
    assert _judge(ticks)["valid"]
    _mark(ticks, 5, jitter_ms=10.001)
    (r,) = _judge(ticks)["reasons"]
    assert r["what"] == "instants woken later than 10 ms"


def test_deadline_misses_are_counted_from_cumulative_reports() -> None:
    ticks = _fleet(20)
    tel = {rid: [_tel(rid, 10, 0), _tel(rid, 50, 0)] for rid in ticks}
    tel["r0"] = [_tel("r0", 10, 0), _tel("r0", 45, 4)]  # 4 of 400: at the bound
    assert _judge(ticks, tel)["valid"]
    tel["r1"] = [_tel("r1", 10, 2), _tel("r1", 45, 3)]  # one more, in the same window
    (r,) = _judge(ticks, tel)["reasons"]
    assert (r["what"], r["from_s"], r["measured"]) == ("instants over their deadline", 4.0, 5 / 400)
    tel["r1"] = [_tel("r1", 10, 2), _tel("r1", 80, 3)]  # a restart counts from zero: not 4–6 s
    assert _judge(ticks, tel)["valid"]


def test_the_emulators_delivery_error_breaks_above_a_tenth_of_a_period() -> None:
    ticks = _fleet(3)
    at_bound = [Span(4.5, 5.5, 10.0, 200)]
    assert _judge(ticks, delivery=at_bound)["valid"]
    v = _judge(ticks, delivery=[Span(4.5, 5.5, 10.5, 200)])
    assert [(r["what"], r["from_s"], r["to_s"]) for r in v["reasons"]] == [
        ("emulator delivery p99", 4.0, 6.0)
    ]
    assert "emulator delivery p99 10.5 ms > 10 ms (4–6 s)" in verdict_line(v, 3)


def test_counted_late_deliveries_break_above_one_percent_and_a_few() -> None:
    ticks = _fleet(3)
    assert _judge(ticks, delivery=[Span(4.5, 5.5, 50.0, 300, late=3)])["valid"]  # 1 %: at it
    assert _judge(ticks, delivery=[Span(4.5, 5.5, 200.0, 20, late=MIN_EVENTS - 1)])["valid"]
    v = _judge(ticks, delivery=[Span(4.5, 5.5, 50.0, 300, late=4)])
    assert [(r["measured"], r["from_s"]) for r in v["reasons"]] == [(50.0, 4.0)]


def test_a_saturated_cpu_is_named_only_as_the_cause_of_a_broken_bound() -> None:
    ticks = _fleet(3)
    cpu = [Span(t, t + 1.0, 0.99) for t in range(10)]
    v = _judge(ticks, cpu=cpu)
    assert v["valid"] and v["causes"] == []  # busy, but every instant kept: valid
    _mark(ticks, MIN_EVENTS, action="no_pose")
    v = _judge(ticks, cpu=cpu)
    assert [(c["from_s"], c["to_s"]) for c in v["causes"]] == [(4.0, 6.0)]
    assert verdict_line(v, 3).endswith("the machine could not keep up with 3 robots")


def test_a_mesh_reports_its_worst_shards_window() -> None:
    def shard(name: str, p99: float | None) -> dict:
        late = {"n": 10, "p50": 1.0, "p99": p99, "max": p99}
        return {"pid": 1, "cpu_s": 0.0, "rss_mb": 0.0, "t_s": 0.0, "links": {}, "relay": {},
                "unknown_sender": 0, "pending": 0, "lateness_ms": late,
                "lateness_window_ms": late, "fault_commands": {"applied": 0, "refused": 0},
                "shard": name}  # fmt: skip

    merged = wire.merge_emulator_stats({"1/2": shard("1/2", 3.0), "2/2": shard("2/2", 12.0)})
    assert merged["lateness_window_ms"] == {"n": 20, "p50": 1.0, "p99": 12.0, "max": 12.0}
    one = shard("1/1", 3.0)
    decoded = wire.decode_emulator_stats(wire.encode_emulator_stats(one))
    assert decoded["lateness_window_ms"] == one["lateness_window_ms"]
    del one["lateness_window_ms"]  # an emulator of before: not measured
    assert wire.decode_emulator_stats(wire.encode_emulator_stats(one))["lateness_window_ms"] is None
