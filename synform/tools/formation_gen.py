"""Generated tree formations of N robots, for scale runs (pure: same arguments, same scenario).

The formation tree is a balanced ``branching``-ary tree in breadth-first order: robot
``i`` follows robot ``(i - 1) // branching`` (``leader`` is robot 0, then ``f1``, ``f2``, …).
Its shape in the root's frame is a compact disc of slots on a square grid ``spacing_m``
apart, so no two slots collide and every link stays short (a long ρ_d costs steady-state
error on a turning formation, docs/architecture.md, "Rotating formations"):

* the slots are the N grid points nearest the root, which takes the centre;
* followers start on them in breadth-first order and swap slots pairwise while a swap
  shortens the sum of squared link lengths (a bounded local search), so each robot ends
  near its leader.

Eq. 5 then gives each follower's ``(ρ_d, φ_d)`` from its slot and its leader's slot. Every
robot starts on its slot (at rest, heading 0): the run measures whether the formation
*holds*. The leader drives straight at 1 m/s by default: a disc ~``spacing_m·√N`` wide
turning would push its outer robots towards v_max, and a turning leader leaves a
steady-state error growing with ρ_d (docs/architecture.md, "Rotating formations"); driving
straight, any error left in ``up`` is the runtime's.
Delays, clocks and controller are like ``configs/default.toml``: delay 0–1.0 s in whole
periods, clock offsets within ±3 s and drifts within ±50 ppm (seeded); but the controller
avoids nothing (``avoid_slots = 0``): in a grid this dense, with a second of delay, the
start-up transient brings neighbours within reach, every avoiding robot perturbs the
slots of the robots after it, and the formation never settles (docs/obstacles.md, "Known
limits"). Without avoidance the slots keep the robots apart on their own. Followers use the
offset envelope (docs/sync.md) by default: it aligns in a few seconds, where Alg. 3 waits
~δ·K² per syn point, so a short run measures holding rather than waiting.
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np

ROOT_ID = "leader"
MAX_ROBOTS = 300  # the slot search is O(N²) per pass: ~10 s at 300
MAX_SWAP_PASSES = 30


def robot_id(i: int) -> str:
    return ROOT_ID if i == 0 else f"f{i}"


def leader_index(i: int, branching: int) -> int | None:
    return None if i == 0 else (i - 1) // branching


def levels(n_robots: int, branching: int) -> list[list[int]]:
    """Robot indices per tree level (breadth-first)."""
    out, start, width = [], 0, 1
    while start < n_robots:
        out.append(list(range(start, min(n_robots, start + width))))
        start, width = start + width, width * branching
    return out


def _grid_points(n: int, spacing_m: float) -> list[tuple[float, float]]:
    """The ``n`` points of a square grid nearest the origin (ties broken by angle)."""
    r = math.ceil(math.sqrt(n / math.pi)) + 2
    pts = [(i * spacing_m, j * spacing_m) for i in range(-r, r + 1) for j in range(-r, r + 1)]
    # Ties in distance are broken by angle from straight behind the root, then by x.
    pts.sort(key=lambda p: (round(math.hypot(*p), 9), math.atan2(-p[1], -p[0]) % math.tau))
    return pts[:n]


def _links_cost(xy: np.ndarray, i: int, nbrs: list[list[int]]) -> float:
    d = xy[nbrs[i]] - xy[i]
    return float((d * d).sum())


def slots(n_robots: int, branching: int, spacing_m: float) -> list[tuple[float, float]]:
    """Slot of every robot in the root's frame (root at the origin, heading +x)."""
    xy = np.asarray(_grid_points(n_robots, spacing_m))
    nbrs: list[list[int]] = [[] for _ in range(n_robots)]  # leader and followers
    for i in range(1, n_robots):
        j = (i - 1) // branching
        nbrs[i].append(j)
        nbrs[j].append(i)
    for _ in range(MAX_SWAP_PASSES):  # first-improvement swaps of two followers' slots
        improved = False
        for i in range(1, n_robots):
            for k in range(i + 1, n_robots):
                before = _links_cost(xy, i, nbrs) + _links_cost(xy, k, nbrs)
                xy[[i, k]] = xy[[k, i]]
                if _links_cost(xy, i, nbrs) + _links_cost(xy, k, nbrs) < before - 1e-9:
                    improved = True
                else:
                    xy[[i, k]] = xy[[k, i]]
        if not improved:
            break
    return [(float(x), float(y)) for x, y in xy]


def tree_scenario(
    n_robots: int,
    branching: int = 2,
    spacing_m: float = 2.0,
    duration_s: float = 30.0,
    seed: int = 0,
    reference: tuple[float, float] = (1.0, 0.0),
    fleet: str = "scale",
    delay_mode: str = "envelope",
) -> dict[str, Any]:
    """A raw scenario (validate with ``synform.scenario.loading.scenario_from_dict``)."""
    if not 1 <= n_robots <= MAX_ROBOTS:
        raise ValueError(f"agents: {n_robots} is not in [1, {MAX_ROBOTS}]")
    if branching < 1:
        raise ValueError(f"branching: {branching} must be at least 1")
    if not spacing_m > 0:
        raise ValueError(f"spacing_m: {spacing_m} must be > 0")
    rng = random.Random(seed)
    xy = slots(n_robots, branching, spacing_m)
    robots: dict[str, Any] = {}
    for i in range(n_robots):
        clock = {
            "offset_s": round(rng.uniform(-3.0, 3.0), 3),
            "drift_ppm": round(rng.uniform(-50.0, 50.0), 1),
        }
        x, y = xy[i]
        r: dict[str, Any] = {"pose": {"x_m": x, "y_m": y, "theta_deg": 0.0}, "clock": clock}
        j = leader_index(i, branching)
        if j is None:
            r["reference"] = {"v_mps": reference[0], "w_radps": reference[1]}
        else:
            # Eq. 5 at heading 0: slot_i = slot_j − ρ·(cos φ, sin φ).
            dx, dy = xy[j][0] - x, xy[j][1] - y
            r["leader"] = robot_id(j)
            r["delay_mode"] = delay_mode
            r["rho_m"] = math.hypot(dx, dy)
            r["phi_deg"] = math.degrees(math.atan2(dy, dx))
        robots[robot_id(i)] = r
    return {
        "name": f"tree_{n_robots}",
        "description": f"generated: {n_robots} robots, {branching}-ary tree, slots {spacing_m} m",
        "fleet": fleet,
        "seed": seed,
        "duration_s": duration_s,
        "period_s": 0.1,
        "settle_threshold_m": 0.2,
        # No collision avoidance: see the module docstring.
        "controller": {"horizon": 10, "extrapolation_steps": 5, "avoid_slots": 0},
        "network": {
            "dmin_s": 0.0,
            "dmax_s": 1.0,
            "delay": {"dist": "uniform_steps", "min_steps": 0, "max_steps": 10},
        },
        "robots": robots,
    }


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def to_toml(raw: dict[str, Any]) -> str:
    """TOML text of a raw scenario like :func:`tree_scenario`'s: top-level values, one table
    per section (``robots.<id>`` each), deeper maps inline."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for section, body in raw.items():
        if not isinstance(body, dict):
            continue
        tables = body.items() if section == "robots" else [(None, body)]
        for name, table in tables:
            lines += ["", f"[{section}.{name}]" if name else f"[{section}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
