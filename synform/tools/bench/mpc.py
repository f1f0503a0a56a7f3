"""``synform bench mpc``: the shipped controller against CasADi + IPOPT, in one closed loop.

Both controllers drive follower f1 of ``paper_4_1_circle`` (leader on its reference,
no delay) from the same start; each tick's solve time and the whole agent tick are timed,
and the two closed-loop trajectories are compared pose by pose. The shipped solver is timed
on the same loop with the slot reference too (``slot``), whose NLP has the same size, and
with four obstacles beside f1's path, all four sensed at every tick so that every object slot
of the controller is filled (``obstacles``): the solves with collision avoidance.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from synform import assembly
from synform.agents.alg1_unified_control import UnifiedAgent
from synform.assembly.solver_cache import mpc_solver
from synform.messages import Received, Sensed
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.world import World
from synform.tools.bench.stats import summary_ms

CLOCKS = {"wall": time.perf_counter, "thread": time.thread_time}  # what times the solves
OBSTACLE_STEPS = (100, 200, 300, 400)  # f1's path at these ticks, without obstacles
OBSTACLE_RADIUS_M = 0.4
OBSTACLE_OFFSET_M = 0.3  # beside the path: f1 has to bend around each


def _closed_loop(
    solver: str,
    codegen: bool,
    steps: int,
    reference: str,
    sensed: tuple[Sensed, ...] = (),
    timer: Callable[[], float] = time.perf_counter,
    horizon: int | None = None,
) -> dict:
    sets = [f'controller.reference="{reference}"']
    if horizon is not None:
        sets.append(f"controller.horizon={horizon}")
    scn = load_scenario(resolve_scenario("paper_4_1_circle"), sets)
    specs = {rid: assembly.agent_spec(scn, rid) for rid in ("leader", "f1")}
    specs = {
        rid: dataclasses.replace(
            s,
            mpc=(mpc := dataclasses.replace(s.mpc, solver=solver)),
            mpc_compiled=mpc_solver(mpc, codegen),
        )
        for rid, s in specs.items()
    }
    agents = {rid: UnifiedAgent(s, timer=timer) for rid, s in specs.items()}
    world = World({rid: assembly.initial_pose(scn, rid) for rid in specs})
    dt = scn.period_s
    solve, overhead, poses = [], [], []
    for k in range(steps):
        t = k * dt
        lead = agents["leader"].tick(k, t, world.pose_at("leader", t))
        pose = world.pose_at("f1", t)
        t0 = timer()
        res = agents["f1"].tick(k, t, pose, [Received(lead.message, t)], sensed)
        tick_ms = 1e3 * (timer() - t0)
        if res.solve_ms is not None:
            solve.append(res.solve_ms)
            overhead.append(tick_ms - res.solve_ms)
        poses.append(pose)
        world.apply("leader", t, lead.command)
        world.apply("f1", t, res.command)
    return {
        "backend": getattr(agents["f1"].controller, "backend", "none"),
        "solve": summary_ms(solve),
        "python_overhead": summary_ms(overhead),
        "poses": np.asarray(poses),
        "radius_m": specs["f1"].radius_m,
        "horizon": scn.controller.horizon,
    }


def _beside(path: np.ndarray, steps: int) -> tuple[Sensed, ...]:
    """Obstacles just left of ``path`` (f1's poses without obstacles)."""
    return tuple(
        Sensed(
            float(path[k, 0] - OBSTACLE_OFFSET_M * np.sin(path[k, 2])),
            float(path[k, 1] + OBSTACLE_OFFSET_M * np.cos(path[k, 2])),
            OBSTACLE_RADIUS_M,
        )
        for k in OBSTACLE_STEPS
        if k < steps
    )


def run(
    steps: int = 600,
    progress: Callable[[str], None] | None = None,
    clock: str = "wall",
    horizon: int | None = None,
) -> dict:
    """Every closed loop, its solves timed by ``CLOCKS[clock]``; ``horizon`` replaces the
    scenario's N."""
    timer = CLOCKS[clock]
    out = {}
    runs = (
        ("shipped", "sqp", True, "paper"),
        ("ipopt", "ipopt", False, "paper"),
        ("slot", "sqp", True, "slot"),
    )
    for name, solver, codegen, reference in runs:
        if progress:
            progress(name)
        out[name] = _closed_loop(solver, codegen, steps, reference, timer=timer, horizon=horizon)
    if progress:
        progress("obstacles")
    sensed = _beside(out["shipped"]["poses"], steps)
    out["obstacles"] = _closed_loop("sqp", True, steps, "paper", sensed, timer, horizon)
    diff = np.hypot(*(out["shipped"]["poses"][:, :2] - out["ipopt"]["poses"][:, :2]).T)
    result = {
        "steps": steps,
        "clock": clock,
        "scenario": "paper_4_1_circle (f1)",
        "horizon": out["shipped"]["horizon"],
        "max_trajectory_diff_m": float(diff.max()),
        "trajectory_tolerance_m": 1e-3,
    }
    for name in ("shipped", "ipopt", "slot", "obstacles"):
        r = out[name]
        result[name] = {
            "backend": r["backend"],
            **{k: r["solve"][k] for k in ("p50_ms", "p99_ms", "max_ms", "mean_ms")},
            "python_overhead_p50_ms": r["python_overhead"]["p50_ms"],
            "python_overhead_p99_ms": r["python_overhead"]["p99_ms"],
        }
    xy = out["obstacles"]["poses"][:, :2]
    result["obstacles"]["sensed_objects"] = len(sensed)
    radius = out["obstacles"]["radius_m"]
    gaps = [float(np.min(np.hypot(*(xy - (o.x_m, o.y_m)).T))) - o.radius_m - radius for o in sensed]
    result["obstacles"]["min_obstacle_clearance_m"] = min(gaps) if gaps else None
    result["speedup_p50"] = result["ipopt"]["p50_ms"] / result["shipped"]["p50_ms"]
    result["same_trajectory"] = result["max_trajectory_diff_m"] <= result["trajectory_tolerance_m"]
    return result
