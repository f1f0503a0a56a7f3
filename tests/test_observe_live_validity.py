"""`synform up`'s live table says when the run is invalid now (docs/validity.md), from the
newest reports and the emulator's last stats window."""

from __future__ import annotations

from synform import wire
from synform.messages import Telemetry
from synform.observe.live_status import LiveStatus

ROBOTS = ["leader", "f1", "f2", "f3"]


def _report(rid: str, action: str) -> bytes:
    return wire.encode_telemetry(Telemetry(
        robot=rid, epoch=1, step=3, pid=1, t_local_s=0.3, action=action, status="",
        error=None, command=(0.5, 0.0), seq_used=None, ahead_steps=None, idx=None,
        syn_point=False, solve_ms=None, jitter_ms=0.1, pose_rtt_ms=None, tick_ms=1.0,
        deadline_misses=0, skipped_ticks=0, counters={}, cpu_s=0.0, rss_mb=0.0,
    ))  # fmt: skip


def _stats(p99: float) -> bytes:
    late = {"n": 40, "p50": 0.3, "p99": p99, "max": p99}
    return wire.encode_emulator_stats({
        "pid": 1, "cpu_s": 0.5, "rss_mb": 30.0, "t_s": 2.0, "links": {}, "relay": {},
        "unknown_sender": 0, "pending": 0, "lateness_ms": late, "lateness_window_ms": late,
        "fault_commands": {"applied": 0, "refused": 0},
    })  # fmt: skip


def test_the_live_verdict_names_what_is_broken_now() -> None:
    status = LiveStatus(ROBOTS, 0.1)
    for rid in ROBOTS:
        status.on_telemetry("", _report(rid, "control"))
    status.on_emulator_stats("", _stats(4.0))
    assert status.verdict() is None and "INVALID" not in status.line()
    status.on_emulator_stats("", _stats(116.0))
    assert status.verdict() == "run INVALID now: emulator delivery p99 116 ms > 10 ms"
    for rid in ROBOTS[:3]:
        status.on_telemetry("", _report(rid, "no_pose"))
    assert status.verdict().endswith("; 75 % of robots' last instants without their pose")
    assert status.line().endswith(status.verdict())
    assert status.verdict() in str(status.table("t").caption)
