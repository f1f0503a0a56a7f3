"""Each robot's range sensor (pure): the obstacles and other robots within its range.

A robot sees an object when the object's surface is within ``sensing_range_m`` of its own
(surface to surface), at the true instant it asks. Robots are reported with their current
velocity (what a tracking range sensor estimates), obstacles at rest; nearest first, at
most :data:`MAX_SENSED`. With pose noise the sensor itself is exact but its readings are
placed in the world frame through the robot's measured pose (what a robot that converts
its scan with its own pose estimate gets): relative geometry stays true, absolute positions
carry the robot's own measurement error. A robot whose controller avoids nothing gets no
reading: it would go unused, and reading it costs the world O(N) per robot and instant.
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
    x, y, th = world.pose_at(rid, t_s)
    seen: list[tuple[float, Sensed]] = []
    for other, r in spec.robots.items():
        if other == rid:
            continue
        ox, oy, oth = world.pose_at(other, t_s)
        gap = surface_distance_m((x, y), me.radius_m, (ox, oy), r.radius_m)
        if gap <= me.sensing_range_m:
            v = world.velocity_at(other, t_s)[0]
            seen.append((gap, Sensed(ox, oy, r.radius_m, v * math.cos(oth), v * math.sin(oth))))
    for ob in spec.obstacles:
        gap = surface_distance_m((x, y), me.radius_m, (ob.x_m, ob.y_m), ob.radius_m)
        if gap <= me.sensing_range_m:
            seen.append((gap, Sensed(ob.x_m, ob.y_m, ob.radius_m)))
    seen.sort(key=lambda g: g[0])
    out = tuple(s for _, s in seen[:MAX_SENSED])
    measured = world.measure(rid, t_s)
    if measured == (x, y, th):
        return out
    return tuple(_through(s, (x, y, th), measured) for s in out)


Pose = tuple[float, float, float]


def _through(s: Sensed, true: Pose, seen_from: Pose) -> Sensed:
    """``s`` as a robot at ``true`` that believes it is at ``seen_from`` places it."""
    d = seen_from[2] - true[2]
    c, si = math.cos(d), math.sin(d)
    rx, ry = s.x_m - true[0], s.y_m - true[1]
    return Sensed(
        seen_from[0] + c * rx - si * ry,
        seen_from[1] + si * rx + c * ry,
        s.radius_m,
        c * s.vx_mps - si * s.vy_mps,
        si * s.vx_mps + c * s.vy_mps,
    )
