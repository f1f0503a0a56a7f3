"""``synform bench tick``: the CPU one agent instant costs, in one process, without a router.

A leader and its follower of a generated three-robot tree run as the agent process shell
(``AgentProcess``) on an in-memory bus: each instant the world's pose is waiting in the
delivered-pose inbox (the robots move under their own commands, ``step_pose``), and the
leader's trajectory reaches the follower's receive callback half a period after it was
sent. The follower's instant (``AgentProcess.instant_at``) and its receive callback are timed in the
thread's own CPU time; its telemetry says what each instant did (``statuses``).

A live agent sleeps 99 % of a period while other processes use the cores, so its every
instant starts with evicted caches; ``evict_mb`` writes over that many megabytes before
each of the follower's instants to play that part (0: a warm loop). What costs a live
agent more than this -- Zenoh's threads, the wake-up, other processes sharing the caches
-- is what ``bench scale`` measures.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from synform import assembly, wire
from synform.messages import PoseMsg
from synform.runtime.agent_process import AgentProcess
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.unicycle import step_pose
from synform.tools import formation_gen

WARMUP_TICKS = 50  # the first instants wait for the leader's messages and fill caches


class MemoryEndpoint:
    """A publisher (keeps what was put; ``subscribed`` is its matching status), an inbox
    (hands out what was queued), a querier (answers nothing) or a subscription (keeps its
    callback)."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []
        self.queued: list[tuple[str, bytes]] = []
        self.callback: Callable[[str, bytes], None] | None = None
        self.subscribed = True

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)

    def has_subscribers(self) -> bool:
        return self.subscribed

    def drain(self) -> list[tuple[str, bytes]]:
        out, self.queued = self.queued, []
        return out

    def get(self, parameters: str = "") -> list[tuple[str, bytes]]:
        return []

    def undeclare(self) -> None:
        pass


class MemoryBus:
    """What an ``AgentProcess`` declares, by key, in memory (also the agent shell's tests'
    stand-in for a router)."""

    def __init__(self) -> None:
        self.at: dict[str, MemoryEndpoint] = {}

    def _endpoint(self, key: str, *_: Any, **__: Any) -> MemoryEndpoint:
        return self.at.setdefault(key, MemoryEndpoint())

    publisher = querier = inbox = _endpoint

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> MemoryEndpoint:
        end = self._endpoint(key)
        end.callback = callback
        return end

    def token(self, key: str) -> None:
        pass


def _summary(values_ms: list[float]) -> dict[str, float]:
    ordered = sorted(values_ms)
    return {
        "median": statistics.median(ordered),
        "mean": statistics.fmean(ordered),
        "p90": ordered[int(0.9 * (len(ordered) - 1))],
        "max": ordered[-1],
    }


def run(ticks: int = 600, evict_mb: float = 64.0) -> dict:
    """``ticks`` instants of the leader and the follower; the follower's costs in ms."""
    scn = scenario_from_dict(formation_gen.tree_scenario(3, duration_s=ticks * 0.1 + 1.0))
    fleet, dt = scn.fleet, scn.period_s
    robots = ("leader", "f1")
    buses = {r: MemoryBus() for r in robots}
    procs = {
        r: AgentProcess(buses[r], scn, r, assembly.robot_clock(scn, r))  # type: ignore[arg-type]
        for r in robots
    }
    poses = {r: (scn.robots[r].pose.x_m, scn.robots[r].pose.y_m, 0.0) for r in robots}
    rx = buses["f1"].at[f"{wire.key_prefix(fleet)}/rx/f1/*"]
    assert rx.callback is not None
    evict = np.zeros(max(1, int(evict_mb * 1e6 / 8)))
    tick_ms: list[float] = []
    rx_ms: list[float] = []
    for step in range(ticks):
        t_s = step * dt
        for rid, proc in procs.items():
            x, y, th = poses[rid]
            pose = PoseMsg(rid, x, y, th, t_s, step=step)
            buses[rid].at[wire.key_pose_next(fleet, rid)].queued.append(
                (wire.key_pose_next(fleet, rid), wire.encode_pose(pose))
            )
            if rid == "f1" and evict_mb > 0:
                evict += 1.0
            c0 = time.thread_time_ns()
            proc.instant_at(step, t_s)
            if rid == "f1" and step >= WARMUP_TICKS:
                tick_ms.append((time.thread_time_ns() - c0) / 1e6)
            cmd = wire.decode_cmd(buses[rid].at[wire.key_cmd(fleet, rid)].sent[-1])
            poses[rid] = step_pose(x, y, th, cmd.v_mps, cmd.w_radps, dt)
        sent = buses["leader"].at[wire.key_tx(fleet, "leader")].sent
        if sent:
            procs["f1"].play_true_time(t_s + 0.5 * dt)  # it arrives half a period after
            c0 = time.thread_time_ns()
            rx.callback(wire.key_rx(fleet, "f1", "leader"), sent[-1])
            if step >= WARMUP_TICKS:
                rx_ms.append((time.thread_time_ns() - c0) / 1e6)
            sent.clear()
    follower = procs["f1"]
    reports = buses["f1"].at[wire.key_telemetry(fleet, "f1")].sent
    statuses = Counter(wire.decode_telemetry(r).status for r in reports[WARMUP_TICKS:])
    return {
        "ticks": ticks,
        "evict_mb": evict_mb,
        "follower_tick_cpu_ms": _summary(tick_ms),
        "follower_receive_cpu_ms": _summary(rx_ms) if rx_ms else None,
        "follower_statuses": dict(statuses),
        "follower_counters": dict(follower.core.counters),
        "solver": follower.core.spec.mpc_compiled[1] if follower.core.spec.mpc_compiled else None,
    }
