"""``synform bench sim``: how many times faster than real time the sim shell runs, and how
many robot-seconds it simulates per wall second (the figure that says how large a formation
the sim shell carries)."""

from __future__ import annotations

import time

from synform.scenario.schema import Scenario
from synform.sim.simulator import simulate


def run(scn: Scenario, repeats: int = 3) -> dict:
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = simulate(scn)
        walls.append(time.perf_counter() - t0)
    best = min(walls)
    ticks = sum(len(v) for v in result.ticks.values())
    return {
        "scenario": scn.name,
        "virtual_s": scn.duration_s,
        "robots": len(scn.robots),
        "wall_s": walls,
        "speedup_best": scn.duration_s / best,
        "speedup_median": scn.duration_s / sorted(walls)[len(walls) // 2],
        "ticks_per_s": ticks / best,
        "robot_s_per_s": len(scn.robots) * scn.duration_s / best,
    }
