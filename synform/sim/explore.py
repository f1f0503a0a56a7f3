"""``synform explore``: seeded fault exploration in virtual time (after TigerBeetle's simulator).

Run ``i`` of ``--seed S`` has the seed ``S + i``; from it alone it draws a fault schedule
(:func:`draw_faults`, the kinds, targets, times and durations of :data:`RANGES`), simulates
it with ``synform sim --chaos``'s shell until every follower has re-settled after the last
fault (or the stated bound has passed), and holds the run to the invariants of
``sim_world.invariants``. A violation names the run's seed and the one command that replays
it: ``synform explore SCENARIO --runs 1 --seed S+i``.
"""

from __future__ import annotations

import math
import random
import time
import traceback
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from synform.agents.agent_loop import CLOCK_FAULTS_MAX, INBOX_MAX
from synform.scenario.chaos_plan import ChaosPlan, check_plan, plan_from_dict
from synform.scenario.network import FaultCfg
from synform.scenario.schema import Scenario
from synform.sim.simulator import simulate
from synform.sim_world.invariants import (
    INVARIANTS,
    Bounds,
    InstantRecord,
    Violation,
    check_garbage,
    check_instants,
    check_resettle,
)
from synform.sim_world.records import WorldSamples
from synform.sim_world.recovery import fault_report

# What a run may draw (docs/reliability.md, "Explore"). Times are true times of the run.
RANGES: dict[str, Any] = {
    "faults": (1, 4),  # faults per run
    "at_s": (5.0, 25.0),  # when each starts
    "down_s": (0.1, 3.0),  # kill: dead this long
    "step_s": (-5.0, 5.0),  # clock: wall-clock step
    "drift_ppm": (-100.0, 100.0),  # clock: new drift (half the faults)
    "flood_s": (0.5, 5.0),  # flood: this long
    "rate_hz": (50.0, 500.0),  # flood: payloads per second
    "pose_s": (0.1, 3.0),  # pose outage: this long
    "link_s": (0.5, 5.0),  # link fault: this long
    "loss_p": (0.1, 1.0),  # link fault: Bernoulli loss
}
KINDS = ("kill", "clock", "flood", "pose", "link")
HOLD_S = 3.0  # re-settled: under the threshold for this long (as the bundled plans)
RESETTLE_BOUND_S = 300.0  # the stated bound on re-settling after the last fault (docs)


@dataclass
class RunReport:
    seed: int
    faults: list[dict]
    simulated_s: float
    wall_s: float
    resettle_s: float | None
    worst_recovery_s: float | None
    violations: list[Violation] = field(default_factory=list)


def draw_faults(
    rng: random.Random, scn: Scenario, ranges: Mapping[str, Any] = RANGES
) -> list[dict]:
    """A fault schedule within ``ranges``: process and clock faults as chaos-plan entries,
    link faults as the scenario's ``network.faults`` entries (``kind = "link"``), in time
    order."""

    def _u(name: str) -> float:
        lo, hi = ranges[name]
        return round(rng.uniform(lo, hi), 2)

    robots = list(scn.robots)
    followers = [f for _, f in scn.links]
    out = []
    for _ in range(rng.randint(*ranges["faults"])):
        kind = rng.choice(KINDS)
        at = _u("at_s")
        if kind == "kill":
            target = rng.choice([*robots, "emulator", "world"])
            out.append({"kind": kind, "at_s": at, "target": target, "down_s": _u("down_s")})
        elif kind == "clock":
            f = {"kind": kind, "at_s": at, "target": rng.choice(robots)}
            f["step_s"] = _u("step_s") or 1.0
            if rng.random() < 0.5:
                f["drift_ppm"] = _u("drift_ppm")
            out.append(f)
        elif kind == "flood":
            out.append({"kind": kind, "at_s": at, "for_s": _u("flood_s"),
                        "rate_hz": _u("rate_hz")})  # fmt: skip
        elif kind == "pose":
            target = rng.choice([*robots, "*"])
            out.append({"kind": kind, "at_s": at, "target": target, "for_s": _u("pose_s")})
        else:
            s, r = rng.choice(scn.links) if followers else ("*", "*")
            change = rng.choice(("loss", "partition", "duplicate", "corrupt"))
            value: Any = {
                "loss": {"model": "bernoulli", "p": _u("loss_p")},
                "partition": True,
                "duplicate": 0.5,
                "corrupt": 0.5,
            }[change]
            out.append({"kind": "link", "at_s": at, "match": f"{s}->{r}",
                        "for_s": _u("link_s"), change: value})  # fmt: skip
    return sorted(out, key=lambda f: f["at_s"])


def fault_name(f: dict) -> str:
    """``kill_agent``, ``kill_emulator``, ``kill_world``, else the kind."""
    if f["kind"] != "kill":
        return f["kind"]
    return f"kill_{f['target']}" if f["target"] in ("emulator", "world") else "kill_agent"


def fault_end_s(f: dict) -> float:
    return f["at_s"] + f.get("down_s", f.get("for_s", 0.0))


def staged(
    scn: Scenario, faults: list[dict], seed: int, bound_s: float = RESETTLE_BOUND_S
) -> tuple[Scenario, ChaosPlan]:
    """The scenario with the drawn link faults and a duration that leaves room for the
    bound, and the chaos plan of the other faults."""
    last = max((fault_end_s(f) for f in faults), default=0.0)
    duration = last + bound_s + HOLD_S + scn.period_s
    links = tuple(
        FaultCfg.model_validate({k: v for k, v in f.items() if k != "kind"})
        for f in faults
        if f["kind"] == "link"
    )
    network = scn.network.model_copy(update={"faults": (*scn.network.faults, *links)})
    scn = scn.model_copy(update={"duration_s": duration, "network": network})
    entries = [f for f in faults if f["kind"] != "link"]
    plan = plan_from_dict({"seed": seed, "hold_s": HOLD_S, "fault": entries})
    return scn, check_plan(plan, scn, shell="sim")


def resettle_threshold_m(scn: Scenario) -> float:
    """The settle threshold plus ``v_max·δ``: Alg. 3 aligns seqs, not the phase within a
    period, so a follower's steady error carries up to a period's travel, and a restart
    or a clock fault may change that phase (docs/reliability.md, "Explore")."""
    return scn.settle_threshold_m + scn.controller.v_max_mps * scn.period_s


def bounds(scn: Scenario, bound_s: float = RESETTLE_BOUND_S) -> Bounds:
    c = scn.controller
    return Bounds(
        period_s=scn.period_s,
        v_max_mps=c.v_max_mps,
        w_max_radps=c.w_max_radps,
        a_v_max_mps2=c.a_v_max_mps2,
        a_w_max_radps2=c.a_w_max_radps2,
        inbox_max=INBOX_MAX,
        clock_faults_max=CLOCK_FAULTS_MAX,
        resettle_threshold_m=resettle_threshold_m(scn),
        hold_s=HOLD_S,
        resettle_bound_s=bound_s,
    )


class _SettledAfter:
    """``simulate``'s stop rule: every follower under the threshold for ``hold_s`` after
    ``after_s`` (what :func:`check_resettle` then finds)."""

    def __init__(self, after_s: float, b: Bounds) -> None:
        self.after_s, self.b = after_s, b
        self.since: float | None = None

    def __call__(self, s: WorldSamples) -> bool:
        t = s.t_s[-1]
        if t < self.after_s - 1e-9:
            return False
        worst = max((e[-1] for e in s.formation_error_m.values()), default=0.0)
        if not worst < self.b.resettle_threshold_m:
            self.since = None
            return False
        if self.since is None:
            self.since = t
        return t >= self.since + self.b.hold_s - 1e-9


def explore_run(
    scn: Scenario,
    seed: int,
    ranges: Mapping[str, Any] = RANGES,
    bound_s: float = RESETTLE_BOUND_S,
) -> RunReport:
    """One run: draw from ``seed`` within ``ranges``, simulate, check every invariant
    (re-settling within ``bound_s`` of the last fault)."""
    faults = draw_faults(random.Random(seed), scn, ranges)
    run_scn, plan = staged(scn, faults, seed, bound_s)
    b = bounds(run_scn, bound_s)
    last = max(fault_end_s(f) for f in faults)
    trace: list[InstantRecord] = []
    t0 = time.perf_counter()
    try:
        res = simulate(run_scn, seed=seed, plan=plan, trace=trace, stop=_SettledAfter(last, b))
    except Exception:  # the invariant is that there is none
        detail = traceback.format_exc(limit=-3).strip().replace("\n", " | ")
        wall = time.perf_counter() - t0
        return RunReport(seed, faults, math.nan, wall, None, None,
                         [Violation("no_exception", None, None, detail)])  # fmt: skip
    wall = time.perf_counter() - t0
    violations = check_instants(trace, b) + check_garbage(res.garbage_accepted)
    s = res.samples
    took, late = check_resettle(s.t_s, s.formation_error_m, last, b)
    # Each fault's recovery by the same threshold (the run ends once it is re-settled).
    chaos = fault_report(res.chaos or [], s.t_s, s.formation_error_m, b.resettle_threshold_m)
    worst = max((c["recovery_s"] for c in chaos if c["recovery_s"] is not None), default=None)
    return RunReport(seed, faults, res.duration_s, wall, took, worst, violations + late)


def replay_command(scenario: str, seed: int) -> str:
    return f"synform explore {scenario} --runs 1 --seed {seed}"


def summary(
    scenario: str,
    reports: list[RunReport],
    wall_s: float,
    bound_s: float = RESETTLE_BOUND_S,
    threshold_m: float | None = None,
) -> dict[str, Any]:
    """The JSON of ``synform explore``."""
    kinds = Counter(fault_name(f) for r in reports for f in r.faults)
    simulated = sum(r.simulated_s for r in reports if math.isfinite(r.simulated_s))
    resettles = [r.resettle_s for r in reports if r.resettle_s is not None]
    worst = [r.worst_recovery_s for r in reports if r.worst_recovery_s is not None]
    return {
        "scenario": scenario,
        "runs": len(reports),
        "seeds": [r.seed for r in reports],
        "invariants": list(INVARIANTS),
        "faults_drawn": dict(sorted(kinds.items())),
        "faults": sum(len(r.faults) for r in reports),
        "violations": [
            {
                "seed": r.seed,
                "invariant": v.invariant,
                "t_s": v.t_s,
                "robot": v.robot,
                "detail": v.detail,
                "replay": replay_command(scenario, r.seed),
                "faults": r.faults,
            }
            for r in reports
            for v in r.violations
        ],
        "resettle_bound_s": bound_s,
        "resettle_threshold_m": threshold_m,
        "worst_resettle_s": max(resettles, default=None),
        "worst_recovery_s": max(worst, default=None),
        "simulated_s": simulated,
        "wall_s": wall_s,
        "sim_per_wall": simulated / wall_s if wall_s > 0 else None,
    }
