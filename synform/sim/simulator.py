"""``synform sim``: the whole formation in one process, in virtual time.

A seeded discrete-event loop drives the same pure core as the distributed shell (each
robot's ``AgentLoop`` around its ``UnifiedAgent``, the report mapped to a tick row by
``tick_record``): each robot's ticks fall where its own skewed clock puts them; every
message is encoded, carried by its seeded link model and decoded again, exactly as
across the emulator.
Same scenario and seed => the same numbers (solver timings aside).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from synform import assembly
from synform.agents.agent_loop import AgentLoop
from synform.agents.alg1_unified_control import UnifiedAgent
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.messages import Received
from synform.scenario.schema import Scenario
from synform.sim.events import DELIVER, SAMPLE, TICK, EventQueue
from synform.sim_world.ground_truth import grid_size, new_samples, record_sample
from synform.sim_world.metrics import run_metrics
from synform.sim_world.records import TickRecord, WorldSamples, tick_record
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.sensing import sense
from synform.sim_world.world import World
from synform.wire.control import decode_state, encode_state
from synform.wire.fields import WireError


# Event priorities at equal true times: deliveries, then ticks, then ground-truth samples.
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
        return m


@dataclass
class _Robot:
    rid: str
    loop: AgentLoop
    mono0: float  # oscillator reading of tick 0
    followers: list[str]
    drops: dict[str, int] = field(default_factory=dict)

    @property
    def agent(self) -> UnifiedAgent:
        return self.loop.core

    @property
    def clock(self) -> SkewedClock:
        return self.loop.clock

    def tick_true_s(self, step: float) -> float:
        return self.clock.true_at_mono(self.mono0 + step * self.agent.spec.mpc.period_s)


def simulate(
    scn: Scenario,
    seed: int | None = None,
    duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Run ``scn`` for ``duration_s`` of virtual time; ``progress`` gets the true time."""
    seed = scn.seed if seed is None else seed
    duration_s = scn.duration_s if duration_s is None else duration_s
    period = scn.period_s
    order = scn.order()
    world = World({rid: assembly.initial_pose(scn, rid) for rid in order})
    links = assembly.build_links(scn, seed)
    robots: dict[str, _Robot] = {}
    for rid in order:
        clock = assembly.robot_clock(scn, rid)
        # The solve-time measurement is the only wall-clock read, and it decides nothing.
        agent = UnifiedAgent(assembly.agent_spec(scn, rid), epoch=0, timer=time.perf_counter)
        robots[rid] = _Robot(
            rid=rid,
            loop=AgentLoop(agent, clock),
            mono0=first_tick_mono(clock, period, 0.0),
            followers=[f for (s, f) in scn.links if s == rid],
        )
    ticks: dict[str, list[TickRecord]] = {rid: [] for rid in order}
    spec = assembly.run_spec(scn, duration_s)
    samples = new_samples(spec)
    decode_errors: dict[str, int] = {rid: 0 for rid in order}
    events: list[dict] = []

    queue = EventQueue(duration_s)
    push = queue.push
    for rid, rb in robots.items():
        push(rb.tick_true_s(0), TICK, (rid, 0))
    for k in range(grid_size(duration_s, period)):
        push(k * period, SAMPLE, k)

    for t, kind, item in queue:
        if kind == DELIVER:
            receiver, payload = item  # type: ignore[misc]
            try:
                msg = decode_state(payload)
            except WireError:
                decode_errors[receiver] += 1
                continue
            rb = robots[receiver]
            if not rb.loop.offer(Received(msg, rb.clock.local(t))):
                rb.drops["inbox_full"] = rb.drops.get("inbox_full", 0) + 1
        elif kind == TICK:
            rid, step = item  # type: ignore[misc]
            rb = robots[rid]
            pose = world.pose_at(rid, t)
            sensed = sense(spec, world, rid, t)
            it = rb.loop.instant(step, rb.clock.local(t), pose, sensed)
            assert it.command is not None and it.message is not None  # a pose: a core tick
            world.apply(rid, t, spec.robots[rid].actuate(it.command))
            est = it.estimate
            phase = None
            if est is not None and est.seq is not None:
                leader = robots[rb.agent.spec.leader_id]  # type: ignore[index]
                phase = t - leader.tick_true_s(est.seq + est.ahead_steps)
            if est is not None and est.syn_point:
                events.append({"t_s": t, "robot": rid, "event": "syn_point", "seq": est.seq})
            tel = rb.loop.telemetry(it, {})
            ticks[rid].append(tick_record(rid, step, t, pose, it.command, tel, phase))
            payload = encode_state(it.message)
            for f in rb.followers:
                for t_deliver, delivered in links[(rid, f)].transmit(t, payload):
                    push(t_deliver, DELIVER, (f, delivered))
            push(rb.tick_true_s(step + 1), TICK, (rid, step + 1))
        else:
            record_sample(spec, world, samples, t)
            if progress is not None:
                progress(t)

    counters = {}
    for rid, rb in robots.items():
        c = dict(rb.agent.counters)
        c.update(rb.drops)
        c["decode_errors"] = decode_errors[rid]
        c["solver_failures"] = rb.agent.solver_failures
        counters[rid] = c
    events = sorted(events + list(spec.fault_windows), key=lambda e: e["t_s"])
    link_stats = {link.name: link.stats.as_dict() for link in links.values()}
    return SimResult(scn, spec, seed, duration_s, ticks, samples, counters, events, link_stats)
