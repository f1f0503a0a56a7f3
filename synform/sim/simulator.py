"""``synform sim``: the whole formation in one process, in virtual time.

A seeded discrete-event loop drives the same pure core as the distributed shell: each
robot's ticks fall where its own skewed clock puts them; every message is encoded,
carried by its seeded link model and decoded again, exactly as across the emulator.
Same scenario and seed => the same numbers (solver timings aside).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from synform import assembly
from synform.agents.alg1_unified_control import UnifiedAgent
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.messages import Received
from synform.scenario.schema import Scenario
from synform.sim.events import DELIVER, SAMPLE, TICK, EventQueue
from synform.sim_world.ground_truth import grid_size, new_samples, record_sample
from synform.sim_world.metrics import run_metrics
from synform.sim_world.records import TickRecord, WorldSamples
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
    agent: UnifiedAgent
    clock: SkewedClock
    mono0: float  # oscillator reading of tick 0
    followers: list[str]
    inbox: list[Received] = field(default_factory=list)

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
        robots[rid] = _Robot(
            rid=rid,
            # The solve-time measurement is the only wall-clock read, and it decides nothing.
            agent=UnifiedAgent(assembly.agent_spec(scn, rid), epoch=0, timer=time.perf_counter),
            clock=clock,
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
            rb.inbox.append(Received(msg, rb.clock.local(t)))
        elif kind == TICK:
            rid, step = item  # type: ignore[misc]
            rb = robots[rid]
            pose = world.pose_at(rid, t)
            sensed = sense(spec, world, rid, t)
            res = rb.agent.tick(step, rb.clock.local(t), pose, rb.inbox, sensed)
            rb.inbox = []
            world.apply(rid, t, spec.robots[rid].actuate(res.command))
            est = res.estimate
            phase = None
            if est is not None and est.seq is not None:
                leader = robots[rb.agent.spec.leader_id]  # type: ignore[index]
                phase = t - leader.tick_true_s(est.seq + est.ahead_steps)
            if est is not None and est.syn_point:
                events.append({"t_s": t, "robot": rid, "event": "syn_point", "seq": est.seq})
            e = res.error or (None, None, None)
            ticks[rid].append(
                TickRecord(
                    robot=rid,
                    step=step,
                    t_true_s=t,
                    t_local_s=rb.clock.local(t),
                    x=pose[0],
                    y=pose[1],
                    theta=pose[2],
                    v_cmd=res.command[0],
                    w_cmd=res.command[1],
                    e_x=e[0],
                    e_y=e[1],
                    e_theta=e[2],
                    action=res.action,
                    status=str(est.status) if est is not None else "",
                    seq_used=est.seq if est is not None else None,
                    ahead_steps=est.ahead_steps if est is not None else None,
                    idx=est.idx if est is not None else None,
                    syn_point=bool(est is not None and est.syn_point),
                    phase_error_s=phase,
                    solve_ms=res.solve_ms,
                )
            )
            payload = encode_state(res.message)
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
        c["decode_errors"] = decode_errors[rid]
        c["solver_failures"] = rb.agent.solver_failures
        counters[rid] = c
    events = sorted(events + list(spec.fault_windows), key=lambda e: e["t_s"])
    link_stats = {link.name: link.stats.as_dict() for link in links.values()}
    return SimResult(scn, spec, seed, duration_s, ticks, samples, counters, events, link_stats)
