"""``synform sim``: the whole formation in one process, in virtual time.

A seeded discrete-event loop drives the same pure core as the distributed shell (each
robot's ``AgentLoop`` around its ``UnifiedAgent``, the report mapped to a tick row by
``tick_record``): each robot's ticks fall where its own skewed clock puts them; every
message is encoded, carried by its seeded link model and decoded again, exactly as
across the emulator.

With a chaos plan (``--chaos``, the format of ``up --chaos``) it injects the plan's faults
in virtual time, as the distributed shell meets them (docs/reliability.md, "Chaos in
virtual time"): a killed agent ticks no more and the world's actuator watchdog brakes its
robot; restarted, it is a new ``AgentLoop`` with a new epoch on the robot's clock; a killed
emulator loses every message in flight, relays nothing, carries no pose and no command,
and the world sees every agent's token vanish; restarted, its links start again from the
seed; a killed world answers no pose, takes no command and brakes every robot once a
period (what a resumed world does for its outage); a pose fault withholds poses; a clock
fault reaches the agent's loop; a flood sends garbage round-robin to every key's real
decoder. Same scenario, plan and seed => the same numbers (solver timings aside).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from synform import assembly, wire
from synform.agents.agent_loop import AgentLoop
from synform.agents.alg1_unified_control import AgentSpec, UnifiedAgent
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.agents.delay import LeaderEstimate
from synform.messages import Received
from synform.scenario.chaos_plan import ChaosPlan
from synform.scenario.schema import Scenario
from synform.sim.chaos_faults import ChaosFaults, flood_routes
from synform.sim.events import DELIVER, FAULT, SAMPLE, TICK, EventQueue
from synform.sim_world.ground_truth import grid_size, new_samples, record_sample
from synform.sim_world.invariants import InstantRecord
from synform.sim_world.metrics import run_metrics
from synform.sim_world.records import PublishedPlan, TickRecord, WorldSamples, tick_record
from synform.sim_world.recovery import fault_report
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.sensing import sense
from synform.sim_world.world import braked
from synform.wire.fields import WireError
from synform.wire.garbage import decoders, templates


@dataclass
class SimResult:
    scenario: Scenario
    spec: RunSpec
    seed: int
    duration_s: float
    ticks: dict[str, list[TickRecord]]
    samples: WorldSamples
    counters: dict[str, dict[str, int]]
    events: list[dict] = field(default_factory=list)
    links: dict[str, dict] = field(default_factory=dict)  # per-link counters (LinkStats)
    chaos: list[dict] | None = None  # chaos_event records (start and end), with a plan
    world_drops: dict[str, int] = field(default_factory=dict)
    garbage_accepted: int = 0  # flood payloads a decoder took (the invariants want 0)
    # robot -> the first traceback of a plugin that raised in it (its safe stop)
    plugin_tracebacks: dict[str, str] = field(default_factory=dict)
    # robot -> every trajectory it published (``keep_plans`` only; the run folder's plans/)
    plans: dict[str, list[PublishedPlan]] | None = None
    # robot -> the traceback of its world model's failure (it stopped where it was)
    world_model_tracebacks: dict[str, str] = field(default_factory=dict)

    @property
    def metrics(self) -> dict:
        m = run_metrics(
            self.spec,
            "sim",
            self.seed,
            self.duration_s,
            self.ticks,
            self.samples,
            self.counters,
        )
        m["links"] = self.links
        m["plugins"] = [p.report() for p in self.scenario.plugins.values()]
        if self.world_drops:
            m["runtime"] = {"world": {"drops": dict(sorted(self.world_drops.items()))}}
        if self.chaos is not None:
            s = self.samples
            m["chaos"] = fault_report(
                self.chaos, s.t_s, s.formation_error_m, self.spec.settle_threshold_m
            )
        return m


@dataclass
class _Robot:
    """One incarnation of a robot's agent (a restart makes a new one, with a new epoch)."""

    rid: str
    loop: AgentLoop
    mono0: float  # oscillator reading of its tick 0
    drops: dict[str, int] = field(default_factory=dict)
    alive: bool = True
    newest_leader_epoch: int | None = None  # of the messages its inbox took in

    @property
    def agent(self) -> UnifiedAgent:
        return self.loop.core

    @property
    def clock(self) -> SkewedClock:
        return self.loop.clock

    @property
    def epoch(self) -> int:
        return self.loop.epoch

    def tick_true_s(self, step: float) -> float:
        return self.clock.true_at_mono(self.mono0 + step * self.agent.spec.mpc.period_s)

    def drop(self, reason: str) -> None:
        self.drops[reason] = self.drops.get(reason, 0) + 1


CLAIM_TOL_STEPS = 1e-8  # float rounding of the claim and the truth (a µs is 1e-5 steps)


class _Sim(ChaosFaults):
    """The state of one virtual-time run (``simulate``)."""

    def __init__(
        self,
        scn: Scenario,
        seed: int,
        duration_s: float,
        plan: ChaosPlan | None,
        trace: list[InstantRecord] | None,
        keep_plans: bool = False,
    ) -> None:
        self.scn, self.seed, self.plan, self.trace = scn, seed, plan, trace
        self.period = scn.period_s
        order = scn.order()
        self.links = assembly.build_links(scn, seed)
        self.spec = assembly.run_spec(scn, duration_s, seed)
        self.world = self.spec.new_world()
        self.specs: dict[str, AgentSpec] = {rid: assembly.agent_spec(scn, rid) for rid in order}
        self.followers = {rid: [f for (s, f) in scn.links if s == rid] for rid in order}
        self.queue = EventQueue(duration_s)
        self.robots: dict[str, _Robot] = {}
        self.incarnations: dict[tuple[str, int], _Robot] = {}  # (robot, epoch) -> it
        self.seq_max: dict[tuple[str, int], int] = {}  # (robot, epoch) -> newest seq sent
        self.ticks: dict[str, list[TickRecord]] = {rid: [] for rid in order}
        self.plans: dict[str, list[PublishedPlan]] | None = (
            {rid: [] for rid in order} if keep_plans else None
        )
        self.samples = new_samples(self.spec)
        self.events: list[dict] = []
        self.chaos: list[dict] | None = [] if plan is not None else None
        self.down = {"world": 0, "emulator": 0}  # kills in force
        self.emulator_gen = 0  # messages in flight through an older emulator are lost
        self.waiting: list[str] = []  # restarted agents waiting for the world to show
        self.no_pose: dict[str, int] = dict.fromkeys(order, 0)  # pose faults in force
        self.world_drops: dict[str, int] = {}
        self.garbage_accepted = 0
        # Instants whose envelope claimed bounds the leader's true step was outside of.
        self.bound_violations = {
            rid: 0 for rid, r in scn.robots.items() if r.leader and r.delay_mode == "envelope"
        }
        self.flood_keys = decoders(scn.fleet, order, scn.links)  # as ``up --chaos`` floods
        self.flood_routes = flood_routes(scn)
        self.valid = {rid: templates(rid) for rid in order}
        for rid in order:
            self._start(rid, 0.0, epoch=0)
        for k in range(grid_size(duration_s, self.period)):
            self.queue.push(k * self.period, SAMPLE, k)
        for i, f in enumerate(plan.fault if plan is not None else ()):
            self.queue.push(f.at_s, FAULT, (self._inject, i, f))

    # -- agents ------------------------------------------------------------------------------

    def _start(self, rid: str, t_s: float, epoch: int) -> None:
        """Agent ``rid`` starts at ``t_s``: a new incarnation, its first instant queued where
        its wall clock next crosses a multiple of δ. A restart keeps the robot's clock (a
        process restart does not reset the hardware clock), so its sampling phase too."""
        old = self.robots.get(rid)
        clock = assembly.robot_clock(self.scn, rid) if old is None else old.clock
        # The solve-time measurement is the only wall-clock read, and it decides nothing.
        agent = UnifiedAgent(self.specs[rid], epoch=epoch, timer=time.perf_counter)
        rb = _Robot(
            rid=rid,
            loop=AgentLoop(agent, clock, pose_filter=assembly.pose_filter(self.scn)),
            mono0=first_tick_mono(clock, self.period, t_s),
        )
        self.robots[rid] = rb
        self.incarnations[(rid, epoch)] = rb
        self.queue.push(rb.tick_true_s(0), TICK, (rb, 0))

    @property
    def world_up(self) -> bool:
        return not self.down["world"]

    @property
    def emulator_up(self) -> bool:
        return not self.down["emulator"]

    def _connected(self) -> bool:
        return self.world_up and self.emulator_up

    def _tick(self, t: float, rb: _Robot, step: int) -> None:
        if self.robots[rb.rid] is not rb or not rb.alive:
            return  # an instant of a killed incarnation
        rid, world = rb.rid, self.world
        posed = self._connected() and not self.no_pose[rid]
        pose = world.measure(rid, t) if posed else None
        sensed = sense(self.spec, world, rid, t) if posed else ()
        inbox, pending = rb.loop.queued
        held = world.velocity_at(rid, t)
        it = rb.loop.instant(step, rb.clock.local(t), pose, sensed, held)
        est = it.estimate
        if est is not None and est.sync is not None:
            self._check_claim(t, rb, est)
        applied = it.command is not None and self._connected()
        if self.trace is not None:
            self._trace(t, rb, it.command if applied else None, est, held, inbox, pending)
        if applied:
            truth = world.pose_at(rid, t)
            measured = pose if world.last_measured(rid) is not None else None
            world.apply(rid, t, self.spec.robots[rid].actuate(it.command))  # type: ignore[arg-type]
            phase = None
            if est is not None and est.seq is not None:
                leader = self.incarnations.get((rb.agent.spec.leader_id, rb.agent.leader_epoch))  # type: ignore[arg-type]
                if leader is not None:
                    phase = t - leader.tick_true_s(est.seq + est.ahead_steps)
            if est is not None and est.syn_point:
                self.events.append({"t_s": t, "robot": rid, "event": "syn_point", "seq": est.seq})
            tel = rb.loop.telemetry(it, {})
            row = tick_record(rid, step, t, truth, it.command, tel, phase, measured)  # type: ignore[arg-type]
            self.ticks[rid].append(row)
        if it.message is not None:
            self.seq_max[(rid, rb.epoch)] = step
            if self.plans is not None:
                m = it.message
                self.plans[rid].append(PublishedPlan(t, m.stime_s, m.seq, m.traj))
            if self.emulator_up:
                self._transmit(t, rid, wire.encode_state(it.message))
        if rb.loop.clock_faults_pending:  # as the agent process: at the end of the instant
            rb.loop.apply_clock_faults(t)
        self.queue.push(rb.tick_true_s(step + 1), TICK, (rb, step + 1))

    def _check_claim(self, t: float, rb: _Robot, est: LeaderEstimate) -> None:
        """Ground truth against the envelope's claim: the leader's true step at ``t`` lies
        within the bounds it gave (docs/sync.md, "Sound or says it is not")."""
        leader = self.incarnations.get((rb.agent.spec.leader_id, rb.agent.leader_epoch))  # type: ignore[arg-type]
        if leader is None or est.sync is None:
            return
        u = (leader.clock.mono(t) - leader.mono0) / self.period
        if not est.sync.step_lo - CLAIM_TOL_STEPS <= u <= est.sync.step_hi + CLAIM_TOL_STEPS:
            self.bound_violations[rb.rid] += 1

    def _trace(
        self,
        t: float,
        rb: _Robot,
        command: tuple[float, float] | None,
        est: LeaderEstimate | None,
        held: tuple[float, float],
        inbox: int,
        pending: int,
    ) -> None:
        agent = rb.agent
        leader_epoch = agent.leader_epoch
        follower = agent.spec.leader_id is not None
        self.trace.append(  # type: ignore[union-attr]
            InstantRecord(
                t_s=t,
                robot=rb.rid,
                epoch=rb.epoch,
                follower=follower,
                held=held,
                command=command,
                leader_data=not follower or (est is not None and est.state is not None),
                blind=rb.loop.blind > rb.loop.blind_ticks,
                leader_epoch=leader_epoch,
                newest_leader_epoch=rb.newest_leader_epoch,
                seq_used=est.seq if est is not None else None,
                leader_seq_max=self.seq_max.get((agent.spec.leader_id, leader_epoch))  # type: ignore[arg-type]
                if follower
                else None,
                inbox=inbox,
                clock_faults=pending,
                retired=agent.retired_epochs,
            )
        )

    def _transmit(self, t: float, sender: str, payload: bytes) -> None:
        for f in self.followers[sender]:
            for t_deliver, delivered in self.links[(sender, f)].transmit(t, payload):
                self.queue.push(t_deliver, DELIVER, (f, delivered, self.emulator_gen))

    def _deliver(self, t: float, receiver: str, payload: bytes, gen: int) -> None:
        rb = self.robots[receiver]
        if gen != self.emulator_gen or not rb.alive:
            return  # lost with the emulator that carried it, or nobody is listening
        try:
            msg = wire.decode_state(payload)
        except WireError:
            rb.drop("decode_errors")
            return
        if not rb.loop.offer(Received(msg, rb.clock.mono(t) - rb.mono0)):
            rb.drop("inbox_full")
        elif msg.sender == rb.agent.spec.leader_id:
            rb.newest_leader_epoch = max(rb.newest_leader_epoch or msg.epoch, msg.epoch)

    # -- the world ---------------------------------------------------------------------------

    def _sample(self, t: float) -> None:
        record_sample(self.spec, self.world, self.samples, t)
        if self.world_up:  # the watchdog brakes robots whose agent's token is gone
            lost = [r for r, rb in self.robots.items() if not rb.alive or not self.emulator_up]
        else:  # no command reaches an actuator while the world is down
            lost = list(self.robots)
        spec = self.spec
        dv, dw = spec.a_v_max_mps2 * spec.period_s, spec.a_w_max_radps2 * spec.period_s
        for rid in lost:
            cmd = self.world.command(rid)
            if cmd != (0.0, 0.0):
                self.world.apply(rid, t, braked(cmd, dv, dw))

    # -- faults ------------------------------------------------------------------------------

    def _note(self, t: float, event: str, **fields: object) -> None:
        self.events.append({"t_s": t, "event": event, **fields})

    # -- the run -----------------------------------------------------------------------------

    def run(
        self,
        progress: Callable[[float], None] | None,
        stop: Callable[[WorldSamples], bool] | None,
    ) -> float:
        """Every event in time order; returns the true time the run ended at."""
        end = self.spec.duration_s
        for t, kind, item in self.queue:
            if kind == DELIVER:
                self._deliver(t, *item)  # type: ignore[misc]
            elif kind == TICK:
                self._tick(t, *item)  # type: ignore[misc]
            elif kind == FAULT:
                action, *args = item  # type: ignore[misc]
                action(t, *args)
            else:
                self._sample(t)
                if progress is not None:
                    progress(t)
                if stop is not None and stop(self.samples):
                    end = t
                    break
        return end

    def result(self, duration_s: float) -> SimResult:
        counters = {}
        for rid, rb in self.robots.items():
            c = dict(rb.agent.counters)
            c.update(rb.loop.counters)
            c.update(rb.drops)
            c.setdefault("decode_errors", 0)
            c["solver_failures"] = rb.agent.solver_failures
            if rid in self.bound_violations:
                c["envelope_bound_violations"] = self.bound_violations[rid]
            counters[rid] = c
        assembly.add_world_model_errors(self.scn, self.world, counters)
        tracebacks: dict[str, str] = {}
        for (rid, _), rb in self.incarnations.items():
            if rb.agent.plugin_traceback is not None:
                tracebacks.setdefault(rid, rb.agent.plugin_traceback)
        events = sorted(self.events + list(self.spec.fault_windows), key=lambda e: e["t_s"])
        link_stats = {link.name: link.stats.as_dict() for link in self.links.values()}
        spec = self.spec
        if duration_s < spec.duration_s:
            spec = assembly.run_spec(self.scn, duration_s, self.seed)
        return SimResult(
            self.scn, spec, self.seed, duration_s, self.ticks, self.samples, counters, events,
            link_stats, self.chaos, self.world_drops, self.garbage_accepted, tracebacks,
            self.plans, self.world.model_failures(),
        )  # fmt: skip


def simulate(
    scn: Scenario,
    seed: int | None = None,
    duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    plan: ChaosPlan | None = None,
    trace: list[InstantRecord] | None = None,
    stop: Callable[[WorldSamples], bool] | None = None,
    keep_plans: bool = False,
) -> SimResult:
    """Run ``scn`` for ``duration_s`` of virtual time; ``progress`` gets the true time.

    ``plan``: the chaos plan to inject (checked against ``scn``); ``trace``: a list that gets
    every agent instant's :class:`InstantRecord` (for the invariants); ``stop``: asked after
    every ground-truth sample whether the run may end there; ``keep_plans``: keep every
    trajectory each robot publishes (``SimResult.plans``, for a run folder's ``plans/``)."""
    seed = scn.seed if seed is None else seed
    duration_s = scn.duration_s if duration_s is None else duration_s
    sim = _Sim(scn, seed, duration_s, plan, trace, keep_plans)
    return sim.result(sim.run(progress, stop))
