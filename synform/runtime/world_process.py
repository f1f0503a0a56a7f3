"""The world process: owns true time, moves every robot, answers poses, records ground truth.

True time ``T`` is this process's monotonic clock, zero when every robot of the scenario
has declared itself alive (the run starts then; before it, pose queries get no reply and
agents hold still). Commands (``world/cmd/<robot>``) take effect when they arrive, under
zero-order hold (``sim_world.world.World``). Poses are computed at the instant a query
arrives (``world/pose/<robot>``: the pose an agent gets is as old as the reply's trip back)
and published every period from T = 0 on (the first publication starts the agents). A
command that names its sender's next sampling instant (``next_in_s``) is answered on
``world/pose_next/<robot>`` with the pose there under that command (``pose_ahead``), so an
agent needs no query per instant (``docs/protocol.md``, "Poses delivered ahead"). At
``duration_s`` the run's record becomes the same metrics and run folder as ``synform sim``'s.

All state sits in one :class:`~sim_world.ground_truth.GroundTruth` behind one lock, and
every time is read under that lock, so the world never reads itself in its past.

Faults: a robot whose agent's liveliness token is gone (killed, or cut off with the
router) is braked within its bounds by its own actuator watchdog (``GroundTruth.brake``);
a live agent's command is held (zero-order hold) however long it stays.
Faults injected by ``synform up --chaos`` arrive on ``chaos/events``; the metrics get one
``chaos`` entry per fault with the formation's recovery (``synform.fault_report``).
"""

from __future__ import annotations

import logging
import os
import threading
import time

import numpy as np

from synform import assembly, wire
from synform.messages import PoseMsg
from synform.runtime.drop_log import DropLog
from synform.runtime.realtime import sleep_until, usage
from synform.runtime.transport import Bus
from synform.scenario.schema import Scenario
from synform.sim_world.ground_truth import GroundTruth, RunRecord
from synform.sim_world.metrics import run_metrics
from synform.sim_world.recovery import fault_report
from synform.sim_world.sensing import sense

log = logging.getLogger("synform.world")
TELEMETRY_GRACE_S = 0.3  # after the end: the last ticks' reports are still on their way
MAX_CHAOS_EVENTS = 100_000
SILENT_PERIODS = 5  # a live agent without a command for this long is silent (warned, counted)
TELEMETRY_RING_PERIODS = 8  # reports kept between two drains (one period apart)


def _pcts(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    p50, p99 = np.percentile(values, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(np.max(values))}


class WorldProcess:
    """The world of one run. True time starts (T = 0) once every robot's agent is alive, and
    every process named in ``awaited`` too (``up`` names its monitor, so a recording holds
    the run from its first tick)."""

    def __init__(
        self,
        bus: Bus,
        scn: Scenario,
        emulator_pid: int | None = None,
        awaited: tuple[str, ...] = (),
    ) -> None:
        self.bus = bus
        self.scn = scn
        self.emulator_pid = emulator_pid
        self.gt = GroundTruth(assembly.run_spec(scn))
        self.drops = DropLog(log)
        self._lock = threading.Lock()
        self._t0: float | None = None  # monotonic time of T = 0
        self._alive: set[str] = set()
        self._awaited = set(awaited)
        self._all_alive = threading.Event()
        fleet = scn.fleet
        self._pose_pubs = {
            rid: bus.publisher(wire.key_pose(fleet, rid), express=False, droppable=True)
            for rid in scn.robots
        }
        # Droppable: sent from the command callback, which must never block on a congested
        # router (the agent then waits out its pose timeout, a counted ``pose_timeouts``).
        self._next_pubs = {
            rid: bus.publisher(wire.key_pose_next(fleet, rid), droppable=True) for rid in scn.robots
        }
        bus.queryable(wire.key_pose(fleet, "*"), self._on_pose_query)
        bus.subscribe(wire.key_cmd(fleet, "*"), self._on_cmd)
        # Drained once a period by the run loop: a report's arrival time does not matter,
        # and no thread wakes per report. Room for TELEMETRY_RING_PERIODS periods of reports.
        self._telemetry = bus.inbox(
            wire.key_telemetry(fleet, "*"), TELEMETRY_RING_PERIODS * len(scn.robots)
        )
        bus.watch_alive(wire.key_alive(fleet, "agent/*"), self._on_alive)
        for name in awaited:
            bus.watch_alive(wire.key_alive(fleet, name), self._on_awaited)
        bus.subscribe(wire.key_emulator_stats(fleet), self._on_emulator_stats)
        bus.subscribe(wire.key_emulator_events(fleet), self._on_fault_event)
        bus.subscribe(wire.key_chaos(fleet), self._on_chaos)
        self.chaos_events: dict[tuple[int, str], dict] = {}  # (index, phase) -> event
        # The last stats of each emulator shard, and each one's first after T = 0
        # (pid, true time, cpu_s): a restarted shard starts counting its CPU again.
        self._emulator_by_shard: dict[str, dict] = {}
        self._emulator_first: dict[str, tuple[int, float, float]] = {}
        self._cpu_at_start_s = 0.0
        # Misbehaviour per robot (docs/protocol.md, "What the world does with bad input").
        self.early_commands = dict.fromkeys(scn.robots, 0)  # commands before T = 0
        self.silent_spells = dict.fromkeys(scn.robots, 0)  # live, but no command for a while
        self._last_cmd_s: dict[str, float] = {}  # true time of the last accepted command
        self._silent: set[str] = set()  # robots in a silent spell now
        bus.token(wire.key_alive(fleet, "world"))

    def _now_locked(self) -> float:
        assert self._t0 is not None
        return time.monotonic() - self._t0

    # -- callbacks (Zenoh threads: short) --------------------------------------------------

    def _on_pose_query(self, key: str, parameters: str) -> list[tuple[str, bytes]]:
        rid = wire.key_last(key)
        if rid not in self.scn.robots:
            self.drops.drop("pose_unknown_robot", key)
            return []
        with self._lock:
            if self._t0 is None:
                return []  # not started: no pose yet, the agent holds
            t = self._now_locked()
            pose = self.gt.pose(rid, t)
            sensed = sense(self.gt.spec, self.gt.world, rid, t)  # the robot's range sensor
        reply = PoseMsg(rid, *pose, t, sensed)
        return [(wire.key_pose(self.scn.fleet, rid), wire.encode_pose(reply))]

    def _on_cmd(self, key: str, payload: bytes) -> None:
        cmd = self.drops.decoded(
            key, payload, wire.decode_cmd, lambda c: c.robot, "cmd_malformed", "cmd_wrong_robot"
        )
        if cmd is None:
            return
        ahead = None
        with self._lock:
            if self._t0 is None:
                if cmd.robot in self.early_commands:  # an unknown id grows nothing
                    self.early_commands[cmd.robot] += 1
                self.drops.drop("cmd_before_start", key)
                return
            t = self._now_locked()
            reason = self.gt.command(cmd, t)
            if reason is None:
                self._last_cmd_s[cmd.robot] = t
            if reason is None and cmd.next_in_s is not None:
                t_next = t + cmd.next_in_s
                # The scan of that instant too: obstacles are exact, other robots are where
                # their held commands take them (a command sent before then moves them less
                # than one period's worth).
                sensed = sense(self.gt.spec, self.gt.world, cmd.robot, t_next)
                pose_next = self.gt.pose_ahead(cmd.robot, t_next)
                ahead = PoseMsg(cmd.robot, *pose_next, t_next, sensed, step=cmd.step + 1)
        if reason is not None:
            self.drops.drop(f"cmd_{reason}", key)
        elif ahead is not None and not self._next_pubs[cmd.robot].put_unless_closed(
            wire.encode_pose(ahead)
        ):
            self.drops.drop("pose_next_after_close", key)

    def _take_telemetry(self) -> None:
        """Attach every report received since the last call to its tick."""
        for key, payload in self._telemetry.drain():
            tel = self.drops.decoded(
                key, payload, wire.decode_telemetry, lambda t: t.robot,
                "telemetry_malformed", "telemetry_wrong_robot",
            )  # fmt: skip
            if tel is None:
                continue
            with self._lock:
                reason = self.gt.telemetry(tel)
            if reason is not None:
                self.drops.drop(f"telemetry_{reason}", key)

    def _on_emulator_stats(self, key: str, payload: bytes) -> None:
        try:
            stats = wire.decode_emulator_stats(payload)
        except wire.WireError as exc:
            self.drops.drop("emulator_stats_malformed", str(exc))
            return
        with self._lock:
            shard = stats["shard"]
            self._emulator_by_shard[shard] = stats
            first = self._emulator_first.get(shard)
            if self._t0 is not None and (first is None or first[0] != stats["pid"]):
                self._emulator_first[shard] = (stats["pid"], self._now_locked(), stats["cpu_s"])

    def _on_fault_event(self, key: str, payload: bytes) -> None:
        """A run-time fault change the emulator applied: an event of the run (at the true
        time it arrived; before the start, at 0)."""
        try:
            ev = wire.decode_fault_event(payload)
        except wire.WireError as exc:
            self.drops.drop("fault_event_malformed", str(exc))
            return
        with self._lock:
            t = self._now_locked() if self._t0 is not None else 0.0
            self.gt.note(t, ev.pop("event"), **ev)

    def final_emulator_stats(self) -> dict | None:
        """The emulator's stats now (asked for at the end), else the last ones published;
        a mesh's shards merged (``wire.merge_emulator_stats``)."""
        for _, payload in self.bus.get(wire.key_emulator_stats(self.scn.fleet), timeout_s=2.0):
            self._on_emulator_stats("", payload)
        with self._lock:
            by_shard = dict(self._emulator_by_shard)
        return wire.merge_emulator_stats(by_shard) if by_shard else None

    def _emulator_cpu_pct(self, em: dict, duration: float) -> float | None:
        """The emulator's CPU (summed over shards) in % of a core since its first stats."""
        pcts = [
            100.0 * (em["shards"][shard]["cpu_s"] - cpu_s) / (duration - t_s)
            for shard, (pid, t_s, cpu_s) in self._emulator_first.items()
            if duration > t_s and em["shards"].get(shard, {}).get("pid") == pid
        ]
        return sum(pcts) if pcts else None

    def _on_chaos(self, key: str, payload: bytes) -> None:
        try:
            ev = wire.decode_chaos_event(payload)
        except wire.WireError as exc:
            self.drops.drop("chaos_event_malformed", str(exc))
            return
        with self._lock:
            key = (ev["index"], ev["phase"])
            if key in self.chaos_events:
                return  # re-sent: the injector repeats its record every second
            if self._t0 is None or len(self.chaos_events) >= MAX_CHAOS_EVENTS:
                self.drops.drop("chaos_event_unplaced")
                return
            self.chaos_events[key] = ev
            self.gt.note(ev["t_s"], f"chaos_{ev['phase']}", fault=ev["fault"],
                         target=ev["target"], index=ev["index"])  # fmt: skip

    def _on_alive(self, key: str, alive: bool) -> None:
        rid = wire.key_last(key)
        if rid not in self.scn.robots:
            return
        with self._lock:
            (self._alive.add if alive else self._alive.discard)(rid)
            if self._t0 is not None:
                now = self._now_locked()
                self.gt.note(now, "robot_alive" if alive else "robot_lost", robot=rid)
                if alive:  # a restarted agent's silence counts from its return
                    self._last_cmd_s[rid] = now
            self._check_all_alive()
        if self._t0 is not None and not alive:
            log.warning("robot %s is gone", rid)

    def _on_awaited(self, key: str, alive: bool) -> None:
        if alive:
            with self._lock:
                self._awaited.discard(wire.key_last(key))
                self._check_all_alive()

    def _check_all_alive(self) -> None:
        if len(self._alive) == len(self.scn.robots) and not self._awaited:
            self._all_alive.set()

    # -- the run ---------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> RunRecord | None:
        """Wait for the fleet, run ``duration_s`` of true time; None if stopped first."""
        log.info("waiting for robots %s", ", ".join([*self.scn.robots, *self._awaited]))
        while not self._all_alive.wait(0.1):
            if stop.is_set():
                return None
        with self._lock:
            self._t0 = time.monotonic()
            self._cpu_at_start_s = usage()[0]
            self.gt.note(0.0, "run_start")
        log.info("run started: %s, %g s", self.scn.name, self.gt.duration_s)
        period = self.scn.period_s
        k = 0  # publishing at T = 0 starts every agent's clock together
        while not stop.is_set():
            sleep_until(self._t0 + k * period)
            k += 1
            with self._lock:
                t = self._now_locked()
                lost = [rid for rid in self.scn.robots if rid not in self._alive]
                for rid in self.gt.brake(t, lost):
                    self.gt.note(t, "watchdog_stop", robot=rid)
                self._check_silent(t)
                poses = {rid: self.gt.pose(rid, t) for rid in self.scn.robots}
                ended = self.gt.ended
            for rid, pose in poses.items():
                self._pose_pubs[rid].put(wire.encode_pose(PoseMsg(rid, *pose, t)))
            self._take_telemetry()
            if ended:
                break
        if stop.is_set():
            return None
        time.sleep(TELEMETRY_GRACE_S)
        self._take_telemetry()
        with self._lock:
            self.gt.note(self.gt.duration_s, "run_end")
            return self.gt.record()

    def _check_silent(self, t: float) -> None:
        """A live agent that has sent no command for ``SILENT_PERIODS`` periods (since T = 0
        or its last command) starts a silent spell: one warning and one count per spell."""
        limit = SILENT_PERIODS * self.scn.period_s
        for rid in self.scn.robots:
            quiet = rid in self._alive and t - self._last_cmd_s.get(rid, 0.0) > limit
            if quiet and rid not in self._silent:
                self._silent.add(rid)
                self.silent_spells[rid] += 1
                self.gt.note(t, "agent_silent", robot=rid)
                log.warning("robot %s: alive but no command for %.2f s (silent agent)", rid, limit)
            elif not quiet:
                self._silent.discard(rid)

    def metrics(self, rec: RunRecord) -> dict:
        """The metrics JSON of ``docs/metrics.md`` (shell "up"), plus ``processes`` (name ->
        pid) and ``runtime`` (per process: CPU, RSS, loop timing; see docs/protocol.md)."""
        scn = self.scn
        m = run_metrics(
            self.gt.spec,
            "up",
            scn.seed,
            self.gt.duration_s,
            rec.ticks,
            rec.samples,
            rec.counters,
            rec.deadline_misses,
        )
        duration = self.gt.duration_s
        cpu_s, rss_mb = usage()
        processes: dict[str, int] = {"world": os.getpid()}
        if self.emulator_pid is not None:
            processes["emulator"] = self.emulator_pid
        runtime: dict[str, dict] = {
            "world": {
                "cpu_s": cpu_s,
                "cpu_pct": 100.0 * (cpu_s - self._cpu_at_start_s) / duration,
                "max_rss_mb": rss_mb,
                "drops": dict(sorted(self.drops.counts.items())),
            }
        }
        em = self.final_emulator_stats()
        if em is not None:
            m["links"] = em["links"]  # as the sim shell's (network_emulator.link_stats)
            if len(em["shards"]) == 1:
                processes["emulator"] = em["pid"]
            else:  # one process per shard, named as it runs (``emulator-<i>``)
                processes.pop("emulator", None)
                for shard, part in em["shards"].items():
                    index, count = (int(x) for x in shard.split("/"))
                    processes[wire.emulator_name(index, count)] = part["pid"]
            runtime["emulator"] = {
                "cpu_s": em["cpu_s"],
                "cpu_pct": self._emulator_cpu_pct(em, duration),
                "max_rss_mb": em["rss_mb"],
                "delivery_error_ms": em["lateness_ms"],
                "relay": em["relay"],
                "fault_commands": em["fault_commands"],
            }
            if len(em["shards"]) > 1:
                runtime["emulator"]["shards"] = em["shards"]
        for rid in scn.robots:
            reports, ticks = rec.telemetry.get(rid, []), rec.ticks.get(rid, [])
            runtime[rid] = {
                "commands_before_start": self.early_commands[rid],
                "silent_spells": self.silent_spells[rid],
                "ticks_without_report": len(ticks) - len(reports),
            }
            if runtime[rid]["ticks_without_report"]:
                log.warning("robot %s: %d of %d ticks without telemetry",
                            rid, len(ticks) - len(reports), len(ticks))  # fmt: skip
            if not reports:
                continue
            last = reports[-1]
            span_s = ticks[-1].t_true_s - ticks[0].t_true_s
            processes[rid] = last.pid
            runtime[rid] |= {
                "cpu_s": last.cpu_s,
                "cpu_pct": 100.0 * (last.cpu_s - reports[0].cpu_s) / span_s if span_s > 0 else None,
                "max_rss_mb": last.rss_mb,
                "loop_jitter_ms": _pcts([r.jitter_ms for r in reports]),
                "pose_rtt_ms": _pcts([r.pose_rtt_ms for r in reports if r.pose_rtt_ms is not None]),
                "tick_ms": _pcts([r.tick_ms for r in reports]),
                "deadline_misses": last.deadline_misses,
                "skipped_ticks": last.skipped_ticks,
            }
        m["processes"] = processes
        m["runtime"] = runtime
        if self.chaos_events:
            s = rec.samples
            m["chaos"] = fault_report(
                list(self.chaos_events.values()), s.t_s, s.formation_error_m, scn.settle_threshold_m
            )
        return m
