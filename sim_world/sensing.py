"""Each robot's range sensor (pure): the obstacles and other robots within its range.

A robot sees an object when the object's surface is within ``sensing_range_m`` of its own
(surface to surface), at the true instant it asks. Robots are reported with their current
velocity (what a tracking range sensor estimates), obstacles at rest; nearest first, at
most :data:`MAX_SENSED`. A robot whose controller avoids nothing gets no reading: it would
go unused, and reading it costs the world O(N) per robot and instant.
"""

from __future__ import annotations

import math

from synform.messages import Sensed
from synform.sim_world.footprints import surface_distance_m
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.world import World

MAX_SENSED = 16  # objects one reading reports at most (the nearest)


def sense(spec: RunSpec, world: World, rid: str, t_s: float) -> tuple[Sensed, ...]:
    """What robot ``rid`` senses at true time ``t_s``."""
    me = spec.robots[rid]
    if not me.senses:
        return ()
    x, y, _ = world.pose_at(rid, t_s)
    seen: list[tuple[float, Sensed]] = []
    for other, r in spec.robots.items():
        if other == rid:
            continue
        ox, oy, th = world.pose_at(other, t_s)
        gap = surface_distance_m((x, y), me.radius_m, (ox, oy), r.radius_m)
        if gap <= me.sensing_range_m:
            v = world.command(other)[0]
            seen.append((gap, Sensed(ox, oy, r.radius_m, v * math.cos(th), v * math.sin(th))))
    for ob in spec.obstacles:
        gap = surface_distance_m((x, y), me.radius_m, (ob.x_m, ob.y_m), ob.radius_m)
        if gap <= me.sensing_range_m:
            seen.append((gap, Sensed(ob.x_m, ob.y_m, ob.radius_m)))
    seen.sort(key=lambda g: g[0])
    return tuple(s for _, s in seen[:MAX_SENSED])
