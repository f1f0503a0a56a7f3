"""The world process: owns true time, moves every robot, answers poses, records ground truth.

True time ``T`` is this process's monotonic clock, zero when every robot of the scenario
has declared itself alive (the run starts then). A pose query before T = 0 is held and
answered with the pose at T = 0, so agents hold still until then. Commands
(``world/cmd/<robot>``) take effect when they arrive, under zero-order hold
(``sim_world.world.World``). Poses are computed at the instant a query arrives
(``world/pose/<robot>``: the pose an agent gets is as old as the reply's trip back) and
published every period from T = 0 on. The first round starts the agents with the held
replies, and it is never dropped, unlike later ones, which a congested router may shed; it
carries what a reply does (the range sensor's view, the velocity), since a fresh run's
agents control their first instant from it. A
command that names its sender's next sampling instant (``next_in_s``) is answered on
``world/pose_next/<robot>`` with the pose there under that command (``pose_ahead``), so an
agent needs no query per instant (``docs/protocol.md``, "Poses delivered ahead"). A reply
and a pose delivered ahead also carry the velocity the robot's actuators apply (the
actuated command held: its odometry), from which a restarted agent, or one back from a
blind spell, controls on. At ``duration_s`` the run's record becomes the same metrics and
run folder as ``synform sim``'s.

All state sits in one :class:`~sim_world.ground_truth.GroundTruth` behind one lock, and
every time is read under that lock, so the world never reads itself in its past.

Faults: what the world does about lost and silent agents is decided by the pure
``sim_world.watchdog.Watchdog`` (a lost agent's robot brakes within its bounds, a live
agent's command is held however long it stays); this shell reports token changes to it.
Faults injected by ``synform up --chaos`` arrive on ``chaos/events``; the metrics get one
``chaos`` entry per fault with the formation's recovery (``synform.fault_report``).

Resuming: with a checkpoint file, the world writes its whole state there every
``CHECKPOINT_EVERY_S`` of true time (``sim_world.checkpoint``; atomically,
``synform.observe.checkpoint_file``). A world started with that file present continues
that run instead of starting one: the same T = 0 (this host's monotonic clock, or the wall
clock after a reboot), the record so far, every robot braked from the checkpoint's instant
to now (``Watchdog.resume``). A checkpoint that cannot be resumed is an error, never a
silent new run (docs/reliability.md, "A world that resumes").
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from synform import assembly, wire
from synform.messages import PoseMsg
from synform.observe.checkpoint_file import CheckpointFiles, pack
from synform.runtime.drop_log import DropLog
from synform.runtime.realtime import sleep_until, usage
from synform.runtime.transport import Bus, HeldQuery
from synform.runtime.validity_probe import ValidityProbe
from synform.scenario.schema import Scenario
from synform.sim_world.checkpoint import Checkpointer, CheckpointError, Restored, restore
from synform.sim_world.ground_truth import GroundTruth, RunRecord
from synform.sim_world.metrics import run_metrics
from synform.sim_world.recovery import fault_report
from synform.sim_world.sensing import sense
from synform.sim_world.watchdog import SILENT_PERIODS, Watchdog

log = logging.getLogger("synform.world")
TELEMETRY_GRACE_S = 0.3  # after the end: the last ticks' reports are still on their way
MAX_CHAOS_EVENTS = 100_000
TELEMETRY_RING_PERIODS = 8  # reports kept between two drains (one period apart)
CHECKPOINT_EVERY_S = 1.0  # of true time: what a kill can lose (docs/reliability.md)
# After resuming: an agent whose liveliness token has not shown up within this many periods
# is gone (the tokens that exist arrive within milliseconds of subscribing).
RESUME_TOKENS_PERIODS = 3
BOOT_ID = Path("/proc/sys/kernel/random/boot_id")


def _boot_id() -> str | None:
    """This host's boot: within one, ``time.monotonic`` is one clock for every process."""
    try:
        return BOOT_ID.read_text().strip()
    except OSError:
        return None


def scenario_id(scn: Scenario) -> str:
    """The validated scenario's digest: a checkpoint resumes only the run it was taken of."""
    text = json.dumps(scn.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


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
        checkpoint_path: Path | None = None,
    ) -> None:
        self.bus = bus
        self.scn = scn
        self.emulator_pid = emulator_pid
        spec = assembly.run_spec(scn)  # the world models' streams from the scenario's seed
        self.gt = GroundTruth(spec)
        self.dog = Watchdog(tuple(spec.order()), spec.period_s)
        self.drops = DropLog(log)
        self._lock = threading.Lock()
        self._t0: float | None = None  # monotonic time of T = 0
        self._t0_wall = 0.0  # the wall clock's time of T = 0
        self._boot_id = _boot_id()
        self._awaited = set(awaited)
        self._all_alive = threading.Event()
        self._held: dict[str, HeldQuery] = {}  # pose queries before T = 0, per robot
        self._model_failed: set[str] = set()  # robots whose world model failure is logged
        self.chaos_events: dict[tuple[int, str], dict] = {}  # (index, phase) -> event
        # The last stats of each emulator shard, and each one's first after T = 0
        # (pid, true time, cpu_s): a restarted shard starts counting its CPU again.
        self._emulator_by_shard: dict[str, dict] = {}
        self._emulator_first: dict[str, tuple[int, float, float]] = {}
        self._cpu_at_start_s = 0.0
        self._cpu_before_s = 0.0  # CPU of this run's earlier world processes
        self.probe = ValidityProbe(scn.period_s)  # what the validity section is judged on
        self.files = None if checkpoint_path is None else CheckpointFiles(checkpoint_path)
        self._checkpointer = Checkpointer(scenario_id(scn))
        # Per checkpoint: how long it held the lock (wall, taking and encoding), and its CPU
        # time in all (taking, encoding, writing).
        self.checkpoint_ms: list[tuple[float, float]] = []
        self.checkpoint_bytes = 0  # written by the last one
        self.resumes: list[dict[str, float]] = []  # {from_s, at_s} per outage survived
        self._seen: set[str] = set()  # agents whose token this process has seen
        self._reconcile_at_s: float | None = None  # resumed: when unseen agents count as lost
        # Before any callback can touch the state: a checkpoint to continue from.
        restored = self._load_checkpoint()
        if restored is not None:
            self._resume(restored)
        fleet = scn.fleet
        self._pose_pubs = {
            rid: bus.publisher(wire.key_pose(fleet, rid), express=False, droppable=True)
            for rid in scn.robots
        }
        # Droppable: sent from the command callback, which must never block on a congested
        # router (the agent then waits out its pose timeout, a counted ``pose_timeouts``).
        # Batched, not express: it is for the robot's next instant, a period away.
        self._next_pubs = {
            rid: bus.publisher(wire.key_pose_next(fleet, rid), express=False, droppable=True)
            for rid in scn.robots
        }
        bus.holding_queryable(wire.key_pose(fleet, "*"), self._on_pose_query)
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
        bus.token(wire.key_alive(fleet, "world"))

    def _now_locked(self) -> float:
        assert self._t0 is not None
        return time.monotonic() - self._t0

    # -- callbacks (Zenoh threads: short) --------------------------------------------------

    def _on_pose_query(
        self, key: str, parameters: str, held: HeldQuery
    ) -> list[tuple[str, bytes]] | None:
        """The pose now; before T = 0 the query is held and answered with the T = 0 pose
        (the newest one per robot: a waiting agent asks again when its query times out)."""
        rid = wire.key_last(key)
        if rid not in self.scn.robots:
            self.drops.drop("pose_unknown_robot", key)
            return []
        with self._lock:
            if self._t0 is None:
                replaced = self._held.pop(rid, None)
                self._held[rid] = held
            else:
                return [self._pose_reply(rid, self._now_locked())]
        if replaced is not None:
            replaced.answer([])
        return None

    def _pose_reply(self, rid: str, t: float) -> tuple[str, bytes]:
        """A pose query's reply at true time ``t`` (under the lock): the pose as the robot
        measures it (``world.pose_noise``; the publications carry the true one)."""
        self.gt.advance(t)
        pose = self.gt.measured(rid, t)
        sensed = sense(self.gt.spec, self.gt.world, rid, t)  # the robot's range sensor
        velocity = self.gt.world.velocity_at(rid, t)  # what its actuators apply: its odometry
        reply = PoseMsg(rid, *pose, t, sensed, velocity=velocity)
        return wire.key_pose(self.scn.fleet, rid), wire.encode_pose(reply)

    def _on_cmd(self, key: str, payload: bytes) -> None:
        cmd = self.drops.decoded(
            key, payload, wire.decode_cmd, lambda c: c.robot, "cmd_malformed", "cmd_wrong_robot"
        )
        if cmd is None:
            return
        ahead = None
        with self._lock:
            if self._t0 is None:
                self.dog.early(cmd.robot)
                self.drops.drop("cmd_before_start", key)
                return
            t = self._now_locked()
            reason = self.gt.command(cmd, t)
            if reason is None:
                self.dog.command(cmd.robot, t)
            if reason is None and cmd.next_in_s is not None:
                t_next = t + cmd.next_in_s
                # The scan of that instant too: obstacles are exact, other robots are where
                # their held commands take them (a command sent before then moves them less
                # than one period's worth).
                sensed = sense(self.gt.spec, self.gt.world, cmd.robot, t_next)
                pose_next = self.gt.measured(cmd.robot, t_next)
                # The velocity there: the (actuated) command just applied, held until then,
                # or under motor lag and delay what the world's model says the motors reach.
                velocity = self.gt.world.velocity_at(cmd.robot, t_next)
                ahead = PoseMsg(cmd.robot, *pose_next, t_next, sensed, cmd.step + 1, velocity)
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
            if self._t0 is not None and key:  # a periodic one (not the final query's reply)
                self.probe.emulator_stats(shard, stats, self._now_locked())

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
            if alive:
                self._seen.add(rid)
            now = self._now_locked() if self._t0 is not None else None
            event = self.dog.liveness(rid, alive, now)
            if event is not None:
                self.gt.note(now, event, robot=rid)
            self._check_all_alive()
        if self._t0 is not None and not alive:
            log.warning("robot %s is gone", rid)

    def _on_awaited(self, key: str, alive: bool) -> None:
        if alive:
            with self._lock:
                self._awaited.discard(wire.key_last(key))
                self._check_all_alive()

    def _check_all_alive(self) -> None:
        if self.dog.all_alive and not self._awaited:
            self._all_alive.set()

    # -- the run ---------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> RunRecord | None:
        """Wait for the fleet (unless resuming), run to ``duration_s`` of true time; None
        if stopped first (after a last checkpoint)."""
        fresh = self._t0 is None
        if fresh:
            log.info("waiting for robots %s", ", ".join([*self.scn.robots, *self._awaited]))
            while not self._all_alive.wait(0.1):
                if stop.is_set():
                    return None
            with self._lock:
                self._t0 = time.monotonic()
                self._t0_wall = time.time()
                self._cpu_at_start_s = usage()[0]
                self.gt.note(0.0, "run_start")
            log.info("run started: %s, %g s", self.scn.name, self.gt.duration_s)
        period = self.scn.period_s
        # The round at T = 0 (and the held queries' replies) starts every agent's clock
        # together; a resumed world keeps the grid of its first T = 0.
        k = 0 if fresh else math.ceil((time.monotonic() - self._t0) / period - 1e-9)
        next_checkpoint_s = 0.0
        first_round = True
        while not stop.is_set():
            sleep_until(self._t0 + k * period)
            k += 1
            with self._lock:
                t = self._now_locked()
                self._reconcile_tokens(t)
                self.probe.tick(t)
                silent = self.dog.period(self.gt, t)
                start: dict[str, tuple[str, bytes]] = {}
                poses: dict[str, tuple[float, float, float]] = {}
                if first_round:  # as replies (sensed, velocity): fresh agents' first instants,
                    # and the answer to each query held until T = 0 (only held before it)
                    start = {rid: self._pose_reply(rid, t) for rid in self.scn.robots}
                else:
                    poses = {rid: self.gt.pose(rid, t) for rid in self.scn.robots}
                ended = self.gt.ended
                failed = self.gt.world.model_failures()
                held = [(q, start[rid]) for rid, q in self._held.items()]
                self._held.clear()
            for query, reply in held:  # the agents that asked before T = 0 start now
                query.answer([reply])
            for rid in silent:
                limit = self.dog.period_s * SILENT_PERIODS
                log.warning("robot %s: alive but no command for %.2f s (silent agent)", rid, limit)
            for rid in failed.keys() - self._model_failed:  # once each: the robot stays stopped
                self._model_failed.add(rid)
                log.error("robot %s: its world model raised; stopped where it was "
                          "(world_model_errors)\n%s", rid, failed[rid])  # fmt: skip
            for key, payload in start.values():  # it starts the waiting agents: never dropped
                self.bus.put(key, payload)
            for rid, pose in poses.items():
                self._pose_pubs[rid].put(wire.encode_pose(PoseMsg(rid, *pose, t)))
            first_round = False
            self._take_telemetry()
            if ended:
                break
            if t >= next_checkpoint_s:
                self.write_checkpoint()
                next_checkpoint_s = t + CHECKPOINT_EVERY_S
        if stop.is_set():
            self.write_checkpoint()  # an interrupted run can still be resumed
            return None
        time.sleep(TELEMETRY_GRACE_S)
        self._take_telemetry()
        with self._lock:
            self.gt.note(self.gt.duration_s, "run_end")
            return self.gt.record()

    # -- checkpoints -----------------------------------------------------------------------

    def write_checkpoint(self) -> None:
        """The state: taken under the lock, its journal chunk built, and both encoded and
        written outside it (the chunk appended, the head renamed over the old one)."""
        if self.files is None or self._t0 is None:
            return
        t_start, cpu_start = time.perf_counter(), time.thread_time()
        with self._lock:
            shell = {
                "clock": {"boot_id": self._boot_id, "t0_monotonic": self._t0,
                          "t0_wall": self._t0_wall},
                "chaos_events": list(self.chaos_events.values()),
                "drops": dict(self.drops.counts),
                "cpu_s": self._cpu_run_s(),
                "emulator_first": {k: list(v) for k, v in self._emulator_first.items()},
                "resumes": list(self.resumes),
            }  # fmt: skip
            chunk, head = self._checkpointer.take(self.gt, self.dog, shell)
        locked_ms = 1e3 * (time.perf_counter() - t_start)
        chunk_bytes, head_bytes = pack(chunk()), pack(head)  # nothing in them changes now
        try:
            self.checkpoint_bytes = self.files.write(chunk_bytes, head_bytes)
        except OSError as exc:  # the run goes on; a kill now would lose more of it
            self.drops.drop("checkpoint_unwritten", f"{self.files.path}: {exc}")
            return
        self.checkpoint_ms.append((locked_ms, 1e3 * (time.thread_time() - cpu_start)))

    def _load_checkpoint(self) -> Restored | None:
        """The checkpoint to resume, None for a new run; CheckpointError if it cannot be."""
        found = None if self.files is None else self.files.read()
        if found is None:
            return None
        head, chunks = found
        try:
            return restore(self.gt.spec, head, chunks, self._checkpointer.scenario_id)
        except CheckpointError as exc:
            raise CheckpointError(f"{self.files.path}: {exc}") from None

    def _resume(self, r: Restored) -> None:
        """Continue the checkpoint's run: its T = 0, its record, its robots braked since."""
        try:
            sh = r.shell
            clock = sh["clock"]
            t0_wall = float(clock["t0_wall"])
            if clock["boot_id"] is not None and clock["boot_id"] == self._boot_id:
                t0 = float(clock["t0_monotonic"])
            else:
                log.warning("checkpoint of another boot: true time from the wall clock")
                t0 = time.monotonic() - (time.time() - t0_wall)
            chaos = {(int(e["index"]), str(e["phase"])): dict(e) for e in sh["chaos_events"]}
            drops = {str(k): int(n) for k, n in sh["drops"].items()}
            cpu_s = float(sh["cpu_s"])
            first = {str(shard): (int(pid), float(t_s), float(cpu_s))
                     for shard, (pid, t_s, cpu_s) in sh["emulator_first"].items()}  # fmt: skip
            resumes = [{"from_s": float(e["from_s"]), "at_s": float(e["at_s"])}
                       for e in sh["resumes"]]  # fmt: skip
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            where = f"{self.files.path}: shell"
            raise CheckpointError(f"{where}: {type(exc).__name__}: {exc}") from None
        self.gt, self.dog, self._checkpointer = r.gt, r.watchdog, r.checkpointer
        self._t0, self._t0_wall = t0, t0_wall
        self.chaos_events, self._emulator_first = chaos, first
        self.drops.counts.update(drops)
        self._cpu_before_s, self._cpu_at_start_s = cpu_s, usage()[0]
        from_s, now = self.gt.now_s, max(self._now_locked(), self.gt.now_s)
        self.dog.resume(self.gt, now)
        self.resumes = [*resumes, {"from_s": from_s, "at_s": now}]
        self._reconcile_at_s = now + RESUME_TOKENS_PERIODS * self.scn.period_s
        self._all_alive.set()
        log.warning("resumed the run at T = %.2f s from its checkpoint of T = %.2f s (%s): "
                    "robots braked in between", now, from_s, self.files.path)  # fmt: skip

    def _reconcile_tokens(self, t: float) -> None:
        """Resumed: an agent alive at the checkpoint whose token has not come back by now
        was lost while the world was down."""
        if self._reconcile_at_s is None or t < self._reconcile_at_s:
            return
        self._reconcile_at_s = None
        for rid in self.dog.lost_while_down(self.gt, self._seen, t):
            log.warning("robot %s is gone", rid)

    def _cpu_run_s(self) -> float:
        """This run's world CPU since T = 0, over every world process it had."""
        return self._cpu_before_s + usage()[0] - self._cpu_at_start_s

    def metrics(self, rec: RunRecord) -> dict:
        """The metrics JSON of ``docs/metrics.md`` (shell "up"), plus ``processes`` (name ->
        pid) and ``runtime`` (per process: CPU, RSS, loop timing; see docs/protocol.md)."""
        scn = self.scn
        counters = {rid: dict(c) for rid, c in rec.counters.items()}
        assembly.add_world_model_errors(scn, self.gt.world, counters)
        m = run_metrics(
            self.gt.spec,
            "up",
            scn.seed,
            self.gt.duration_s,
            rec.ticks,
            rec.samples,
            counters,
            rec.deadline_misses,
        )
        m["plugins"] = [p.report() for p in scn.plugins.values()]
        duration = self.gt.duration_s
        cpu_s, rss_mb = usage()
        processes: dict[str, int] = {"world": os.getpid()}
        if self.emulator_pid is not None:
            processes["emulator"] = self.emulator_pid
        world: dict[str, Any] = {
            "cpu_s": self._cpu_before_s + cpu_s,
            "cpu_pct": 100.0 * self._cpu_run_s() / duration,
            "max_rss_mb": rss_mb,
            "drops": dict(sorted(self.drops.counts.items())),
        }
        if self.checkpoint_ms:
            locked, cpu = zip(*self.checkpoint_ms, strict=True)
            world["checkpoints"] = {"writes": len(cpu), "last_bytes": self.checkpoint_bytes,
                                    "locked_ms": _pcts(list(locked)),
                                    "cpu_ms": _pcts(list(cpu))}  # fmt: skip
        if self.resumes:
            world["resumes"] = self.resumes
        runtime: dict[str, dict] = {"world": world}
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
                "commands_before_start": self.dog.early_commands[rid],
                "silent_spells": self.dog.silent_spells[rid],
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
        m["validity"] = self.probe.judge(rec, duration, scn.period_s)
        if self.chaos_events:
            s = rec.samples
            m["chaos"] = fault_report(
                list(self.chaos_events.values()), s.t_s, s.formation_error_m, scn.settle_threshold_m
            )
        return m
