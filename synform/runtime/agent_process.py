"""The agent process: one robot, paced by its own skewed clock, around the pure core.

Its true time ``T`` is the run's: its first pose (the world publishes every robot's pose
at its T = 0 and every period after; a pose reply that comes first also counts) says the
world's true time ``t`` it was computed at, and the agent places T = 0 at its arrival
minus ``t`` on its own monotonic clock (``run_start``), late by the pose's one-way trip
(ms). A fresh run's first pose is the world's T = 0 round, so robots start within a
millisecond of each other, as in the sim shell; a restarted process (``synform up --chaos``,
or ``synform agent`` started again by hand) finds its robot's clock where it would be had
it kept running, as the sim keeps it: its oscillator ``mono(T)`` and wall clock
``local(T)`` (``agents.clock.SkewedClock``: the configured offset, drift and clock events,
whose ``at_s`` count from the run's T = 0) are read at the run's true time, so its sampling
phase is unchanged. A live clock fault lives in the process that applied it: a restarted
process's clock is the configured one (docs/reliability.md, "Known limits"). It samples
when its wall clock crosses a multiple of δ (``first_tick_mono``: from T = 0 on a fresh
run, from its first pose after a restart), then every δ of its *oscillator*, so drift
changes its real period. It reads no other process's clock and no Zenoh timestamp: the
world's time reaches it once, as its first pose's ``t``; other robots' only as ``seq`` and
``stime``.

Each sampling instant: fresh pose (with the velocity the robot's actuators apply, which
the loop controls from after a restart or a blind spell) -> the messages that arrived since
the previous instant -> ``UnifiedAgent.tick`` -> command to the world, predicted trajectory
to ``tx/<self>``, telemetry. The command says how far away the next instant is
(``next_in_s``), and the world answers with the pose there (``world/pose_next/<self>``), so
the next instant finds its pose waiting (a late one is awaited up to the pose timeout; a
fresh run's first instant uses the pose that started the agent, ``_start``); an instant
without its pose still sends a command (the held one, or the safe stop's) and so asks for
the next; only an instant whose pose nobody asked for (a restarted agent's first one, one
after a skipped instant) queries the world (``pose_queries``). The predicted trajectory
of a robot with followers is always sent; a leaf follower's (carried by no link) only while
anyone subscribes it. Zenoh callbacks only validate and enqueue; what an instant does --
with or without a pose, the blind-tick budget and the safe stop, the bounded inbox, live
clock faults (``control/clock/<self>``, from ``synform up --chaos``), the last command when
stopping -- is decided by the pure ``agents.agent_loop.AgentLoop``, the same the
virtual-time shell drives. Until a first pose arrives the agent holds still (it has sent no
command, so the world keeps it at rest).
"""

from __future__ import annotations

import logging
import os
import threading
import time

from synform import assembly, wire
from synform.agents.agent_loop import AgentLoop, Instant
from synform.agents.alg1_unified_control import UnifiedAgent
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.messages import CommandMsg, PoseMsg, Received
from synform.runtime.drop_log import DropLog
from synform.runtime.realtime import sleep_until, usage
from synform.runtime.transport import Bus
from synform.scenario.schema import Scenario

log = logging.getLogger("synform.agent")
# Before the run: how long a pose query the world holds waits (a stop waits for it), and
# the pause after one that found no world.
START_QUERY_S = 1.0
NO_WORLD_RETRY_S = 0.1
# Telemetry's CPU time and RSS are read every this many reports: getrusage sums over every
# thread (~70 µs here, a tenth of a tick's Python time).
USAGE_EVERY_REPORTS = 10
AHEAD_MAX = 8  # poses delivered ahead waiting for the next instant (one is due)
# An instant whose pose is late looks for it after AHEAD_POLL_S, then twice as long each
# time up to AHEAD_POLL_MAX_S: a few wake-ups, not one every half millisecond (a fleet of
# agents waiting that way took the CPU the world needed to answer them).
AHEAD_POLL_S = 0.0005
AHEAD_POLL_MAX_S = 0.004
CLOSE_BOUND_S = 0.5  # a session close that takes longer is left to the process's exit


def close_session(bus: Bus, rid: str) -> None:
    """Close ``bus`` within :data:`CLOSE_BOUND_S` (its token goes with it, so the world's
    watchdog takes over the robot); logs how long it took."""
    t0 = time.monotonic()
    closed = bus.close_within(CLOSE_BOUND_S)
    took_s = time.monotonic() - t0
    if closed:
        log.info("%s: stopped (session closed in %.3f s)", rid, took_s)
    else:
        log.warning("%s: stopped (session close abandoned after %.3f s)", rid, took_s)


def run_start(
    clock: SkewedClock, period_s: float, arrival_mono_s: float, pose_t_s: float
) -> tuple[float, float]:
    """Where the first pose puts an agent on the run's clock: (this host's monotonic reading
    at the run's T = 0, the oscillator reading of its first sampling instant).

    The pose was computed at the world's true time ``pose_t_s`` and arrived at
    ``arrival_mono_s``, so T = 0 was at their difference (late by the pose's one-way trip:
    ms, and about as long for every incarnation, so a restarted agent's clock continues
    its robot's). A pose of the run's first period starts the agent with the run, at T = 0 (its
    first instant where its wall clock first reaches a multiple of δ, as in the sim); a
    later one (a restarted agent, or one started by hand mid-run) at ``pose_t_s``, its first
    instant at the next multiple of δ of the wall clock that kept running meanwhile."""
    start_s = 0.0 if pose_t_s < period_s else pose_t_s
    return arrival_mono_s - pose_t_s, first_tick_mono(clock, period_s, start_s)


def new_epoch() -> int:
    """A run identity that differs across restarts: this host's wall clock in µs."""
    return time.time_ns() // 1000


class AgentProcess:
    def __init__(
        self, bus: Bus, scn: Scenario, rid: str, clock: SkewedClock, epoch: int | None = None
    ) -> None:
        self.bus = bus
        self.scn = scn
        self.rid = rid
        self.period_s = scn.period_s
        self.core = UnifiedAgent(
            assembly.agent_spec(scn, rid),
            epoch=new_epoch() if epoch is None else epoch,
            timer=time.perf_counter,
        )
        self.loop = AgentLoop(self.core, clock, pose_filter=assembly.pose_filter(scn))
        spec = self.core.spec
        if spec.controller == "mpc":  # a compiled solver or why not, for the deployment's log
            how = spec.mpc_compiled[1] if spec.mpc_compiled else "interpreted (as configured)"
            log.info("%s: MPC solver %s", rid, how)
        self.drops = DropLog(logging.getLogger(f"synform.agent.{rid}"))
        self._t0: float | None = None  # monotonic time of the run's T = 0, as placed here
        self._mono0 = 0.0  # oscillator reading of this process's first sampling instant
        self.deadline_misses = 0
        self.skipped_ticks = 0
        self._reports = 0
        self._usage = usage()
        # (step, pose) the world delivered ahead for that instant
        self._ahead: tuple[int, PoseMsg] | None = None
        self.pose_queries = 0
        self._plugin_logged = False
        self._asked: int | None = None  # the instant the last command asked the pose of
        fleet = scn.fleet
        self._pose_timeout_s = min(0.02, self.period_s / 2)
        self._pose = bus.querier(wire.key_pose(fleet, rid), self._pose_timeout_s)
        self._cmd = bus.publisher(wire.key_cmd(fleet, rid))  # express: it actuates
        # The message and the telemetry leave together in one of Zenoh's batches: one wake
        # of its sending thread instead of two, a fraction of a ms later than express.
        self._tx = bus.publisher(wire.key_tx(fleet, rid), express=False)
        # A robot with followers always sends its trajectory: Zenoh's matching status can
        # say "no subscriber" for a while after one is declared (seen at 150 agents, the
        # router saturated), and a link must not hang on it. A leaf's goes only to monitors.
        self._has_followers = any(leader == rid for leader, _ in scn.links)
        self._telemetry = bus.publisher(wire.key_telemetry(fleet, rid), express=False)
        self._started = threading.Event()
        self._start_lock = threading.Lock()
        bus.subscribe(f"{wire.key_prefix(fleet)}/rx/{rid}/*", self._on_rx)
        # Polled at each instant: its arrival time does not matter, only its step.
        self._ahead_inbox = bus.inbox(wire.key_pose_next(fleet, rid), AHEAD_MAX)
        # Only the start needs the world's pose publications: undeclared once started.
        self._pose_sub = bus.subscribe(wire.key_pose(fleet, rid), self._on_pose_published)
        bus.subscribe(wire.key_clock_control(fleet, rid), self._on_clock_fault)
        bus.token(wire.key_alive(fleet, f"agent/{rid}"))

    # -- inbox (Zenoh thread) ----------------------------------------------------------------

    def _on_rx(self, key: str, payload: bytes) -> None:
        t0 = self._t0
        if t0 is None:
            self.drops.drop("rx_before_start")
            return
        # On the oscillator, from this process's instant 0 (``Received``): not the wall clock.
        recv_mono_s = self.loop.clock.mono(time.monotonic() - t0) - self._mono0
        msg = self.drops.decoded(
            key, payload, wire.decode_state, lambda m: m.sender, "decode_errors", "rx_wrong_sender"
        )
        if msg is None:
            return
        if not self.loop.offer(Received(msg, recv_mono_s)):
            self.drops.drop("inbox_full")

    def _on_clock_fault(self, key: str, payload: bytes) -> None:
        try:
            robot, step_s, drift_ppm = wire.decode_clock_fault(payload)
        except wire.WireError as exc:
            self.drops.drop("clock_fault_malformed", f"{key}: {exc}")
            return
        if robot != self.rid:
            self.drops.drop("clock_fault_wrong_robot", f"{robot!r} on {key}")
            return
        if not self.loop.offer_clock_fault(step_s, drift_ppm):
            self.drops.drop("clock_fault_full")

    def _apply_clock_faults(self, true_s: float) -> None:
        """Pending live clock faults become events at ``true_s`` (the loop's thread only)."""
        for ev in self.loop.apply_clock_faults(true_s):
            log.warning("%s: clock fault at %.3f s: step %+g s, drift %s ppm",
                        self.rid, ev.at_s, ev.step_s, ev.drift_ppm)  # fmt: skip

    # -- poses -----------------------------------------------------------------------------

    def _fetch_pose(self) -> PoseMsg | None:
        """The world's reply: this robot's pose and what its range sensor sees."""
        return self._pose_of(self._pose.get())

    def _pose_of(self, replies: list[tuple[str, bytes]]) -> PoseMsg | None:
        for key, payload in replies:
            try:
                p = wire.decode_pose(payload)
            except wire.WireError as exc:
                self.drops.drop("pose_malformed", f"{key}: {exc}")
                continue
            if p.robot == self.rid:
                return p
            self.drops.drop("pose_wrong_robot", key)
        return None

    def _delivered(self, step: int) -> PoseMsg | None:
        for key, payload in self._ahead_inbox.drain():
            p = self.drops.decoded(
                key, payload, wire.decode_pose, lambda p: p.robot,
                "pose_malformed", "pose_wrong_robot",
            )  # fmt: skip
            if p is not None and p.step is not None:
                self._ahead = (p.step, p)
        ahead = self._ahead
        return ahead[1] if ahead is not None and ahead[0] == step else None

    def _pose_for(self, step: int) -> tuple[PoseMsg | None, float | None]:
        """The pose of instant ``step``, and how long it took in ms if it was not waiting:
        a pose asked for but not yet delivered is awaited (up to the pose timeout: a query
        would wait for the same busy world); one never asked for is queried."""
        pose = self._delivered(step)
        if pose is not None:
            return pose, None
        q0 = time.monotonic()
        if self._asked == step:
            deadline, pause = q0 + self._pose_timeout_s, AHEAD_POLL_S
            while pose is None and (left := deadline - time.monotonic()) > 0:
                time.sleep(min(pause, left))
                pose = self._delivered(step)
                pause = min(2 * pause, AHEAD_POLL_MAX_S)
            return pose, 1e3 * (time.monotonic() - q0)
        self.pose_queries += 1
        pose = self._fetch_pose()
        return pose, 1e3 * (time.monotonic() - q0)

    def _start(self, arrival_mono_s: float, pose: PoseMsg) -> None:
        """The first sign of the world (the first of its pose publications or a pose reply;
        whichever comes first) places this agent on the run's clock (:func:`run_start`).

        A pose of the run's first period whose robot is at rest (velocity 0: no command
        yet) is also the first instant's: the robot stays where it is until this agent
        commands it, at that instant, less than δ later. A fresh fleet then starts without
        a pose query per robot at once (a world they swamp answers them too late, and an
        instant without a pose sends no command, so the next one queries again)."""
        with self._start_lock:
            if self._t0 is None:
                t0, self._mono0 = run_start(
                    self.loop.clock, self.period_s, arrival_mono_s, pose.t_s
                )
                self._t0 = t0  # last: the rx thread stamps with _mono0 once _t0 is set
                if pose.t_s < self.period_s and pose.velocity == (0.0, 0.0):
                    self._ahead = (0, pose)
                self._started.set()

    def _on_pose_published(self, key: str, payload: bytes) -> None:
        if self._t0 is None:
            now = time.monotonic()
            try:
                pose = wire.decode_pose(payload)
            except wire.WireError:
                return
            if pose.robot == self.rid:
                self._start(now, pose)

    def _wait_first_pose(self, stop: threading.Event) -> bool:
        """Until the world starts this agent: a pose query, which the world holds until
        T = 0 and a running world answers at once (a restarted agent), asked again when it
        times out; or the world's first pose publication, whichever comes first. A query
        answered at once with nothing found no world: the next one waits a moment."""
        log.info("%s: waiting for the world", self.rid)
        key = wire.key_pose(self.scn.fleet, self.rid)
        while not self._started.is_set() and not stop.is_set():
            asked = time.monotonic()
            pose = self._pose_of(self.bus.get(key, START_QUERY_S))
            if pose is not None:
                self._start(time.monotonic(), pose)
            elif time.monotonic() - asked < START_QUERY_S / 2:
                self._started.wait(NO_WORLD_RETRY_S)
        return self._started.is_set()

    # -- the loop ---------------------------------------------------------------------------

    def _true_s(self) -> float:
        assert self._t0 is not None
        return time.monotonic() - self._t0

    def _instant_s(self, mono0: float, step: int) -> float:
        """Own true time of sampling instant ``step``."""
        return self.loop.clock.true_at_mono(mono0 + step * self.period_s)

    def run(self, stop: threading.Event) -> None:
        if not self._wait_first_pose(stop):
            return
        self._pose_sub.undeclare()
        assert self._t0 is not None
        mono0 = self._mono0
        log.info("%s: running (epoch %d) from T = %.3f s", self.rid, self.core.epoch,
                 self._instant_s(mono0, 0))  # fmt: skip
        step = 0
        while not stop.is_set():
            if self.loop.clock_faults_pending:
                self._apply_clock_faults(self._true_s())
            due_s = self._instant_s(mono0, step)
            # No spinning: a hundred agents share two cores (tens of µs later, for no CPU).
            woke_s = sleep_until(self._t0 + due_s, spin_s=0.0) - self._t0
            next_s = self._instant_s(mono0, step + 1)
            self._tick(step, woke_s, woke_s - due_s, next_s)
            done_s = self._true_s()
            if done_s > next_s:
                self.deadline_misses += 1
            step += 1
            while self._instant_s(mono0, step + 1) <= done_s:  # a whole period behind
                step += 1
                self.skipped_ticks += 1
        self._last_command(step)

    def play_true_time(self, true_s: float) -> None:
        """Outside :meth:`run`, for a bench or a test that plays true time: this process's
        clock (the monotonic clock less the run's T = 0) reads ``true_s`` now."""
        self._t0 = time.monotonic() - true_s

    def instant_at(self, step: int, true_s: float) -> None:
        """Sampling instant ``step`` now, at true time ``true_s`` (:meth:`play_true_time`),
        the next one a period later: what :meth:`run` does at each instant, without its
        pacing. The pose is whatever the world delivered for ``step``, else queried."""
        self.play_true_time(true_s)
        self._tick(step, true_s, 0.0, true_s + self.period_s)

    def _last_command(self, step: int) -> None:
        """Stopped while the world still answers (no blind braking yet): the first period of
        the safe stop as the last command; once this agent's token is gone, the robot's
        watchdog in the world brakes it the rest of the way."""
        cmd = self.loop.last_command(step, self.loop.clock.local(self._true_s()))
        if cmd is None:
            return  # the world is gone: the run is over, or braking blind already
        v, w = cmd
        self._cmd.put(wire.encode_cmd(CommandMsg(self.rid, self.core.epoch, step, v, w)))
        log.info("%s: last command (safe stop) v %.3f m/s, w %.3f rad/s", self.rid, v, w)

    def _tick(self, step: int, woke_s: float, jitter_s: float, next_s: float) -> None:
        """Instant ``step`` (woken at true time ``woke_s``); the next one is due at
        ``next_s``."""
        local_s = self.loop.clock.local(woke_s)
        pose, rtt_ms = self._pose_for(step)
        if pose is None:
            self.drops.drop("pose_timeouts")
        if pose is None:
            it = self.loop.instant(step, local_s, None)
        else:
            xyt = (pose.x_m, pose.y_m, pose.theta_rad)
            it = self.loop.instant(step, local_s, xyt, pose.sensed, pose.velocity)
        if it.command is not None:
            self._command(step, *it.command, next_s)
        # A leaf follower's, which no link carries, is not even encoded unless a monitor
        # watches it.
        if it.message is not None and (self._has_followers or self._tx.has_subscribers()):
            self._tx.put(wire.encode_state(it.message))
        self._report(it, jitter_s, woke_s, rtt_ms if pose is not None else None)
        if self.core.plugin_traceback is not None and not self._plugin_logged:
            self._plugin_logged = True  # once: the robot stays stopped, the plugin uncalled
            log.error("%s: a plugin raised; safe stop (plugin_errors)\n%s", self.rid,
                      self.core.plugin_traceback)  # fmt: skip

    def _command(self, step: int, v: float, w: float, next_s: float) -> None:
        """The command of instant ``step``, asking for the pose at ``next_s``."""
        next_in_s = max(next_s - self._true_s(), 0.0)
        self._asked = step + 1
        self._cmd.put(wire.encode_cmd(CommandMsg(self.rid, self.core.epoch, step, v, w, next_in_s)))

    def _report(self, it: Instant, jitter_s: float, woke_s: float, rtt_ms: float | None) -> None:
        """Telemetry of one instant."""
        counters = {
            **self.core.counters,
            **self.loop.counters,
            "decode_errors": 0,
            **self.drops.counts,
            "solver_failures": self.core.solver_failures,
            "pose_queries": self.pose_queries,
        }
        if self._reports % USAGE_EVERY_REPORTS == 0:
            self._usage = usage()
        self._reports += 1
        cpu_s, rss_mb = self._usage
        tel = self.loop.telemetry(
            it,
            counters,
            pid=os.getpid(),
            jitter_ms=1e3 * jitter_s,
            pose_rtt_ms=rtt_ms,
            tick_ms=1e3 * (self._true_s() - woke_s),
            deadline_misses=self.deadline_misses,
            skipped_ticks=self.skipped_ticks,
            cpu_s=cpu_s,
            rss_mb=rss_mb,
        )
        self._telemetry.put(wire.encode_telemetry(tel))
