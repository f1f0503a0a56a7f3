"""A run folder (docs/run_folder.md) as ROS 2 topics: which topic carries what, of which
type, stamped when (docs/ros2.md, "Topics"). Pure: it turns read-back columns into
messages and touches no file."""

from __future__ import annotations

import heapq
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from synform.observe.report.run_data import RunData
from synform.ros2 import ros_types as rt
from synform.scenario.schema import Scenario
from synform.sim_world.formation import desired_pose


def ns_of(t_s: float) -> int:
    """A time in seconds as integer nanoseconds (header stamps and bag log times)."""
    return round(t_s * 1e9)


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    latched: bool = False  # transient local: published once, kept for late joiners


def robot_topics(robot: str, follower: bool, plan: bool = False) -> list[Topic]:
    """The topics of one robot; ``formation_error_m`` only for a follower (the root has no
    slot), ``plan`` only from a run folder that stores the published trajectories."""
    topics = [
        Topic(f"/{robot}/odom", rt.ODOMETRY),
        Topic(f"/{robot}/cmd_vel", rt.TWIST),
        *([Topic(f"/{robot}/plan", rt.PATH)] if plan else []),
        Topic(f"/{robot}/formation_error", rt.VECTOR3_STAMPED),
        Topic(f"/{robot}/local_clock", rt.TIME_REFERENCE),
    ]
    if follower:
        topics.append(Topic(f"/{robot}/formation_error_m", rt.FLOAT64))
    return topics


def scenario_topics(scn: Scenario, plans: bool = False) -> list[Topic]:
    """Every topic an export of a run of ``scn`` has, in order (``plans``: the run folder
    has ``plans/``)."""
    followers = {f for _, f in scn.links}
    topics = [t for r in scn.robots for t in robot_topics(r, r in followers, plans)]
    return [
        *topics,
        Topic("/tf", rt.TF_MESSAGE),
        Topic("/slots", rt.MARKER_ARRAY),
        Topic("/trails", rt.MARKER_ARRAY),
        Topic("/obstacles", rt.MARKER_ARRAY, latched=True),
        Topic("/events", rt.STRING),
    ]


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _tick_messages(run: RunData, robot: str) -> Iterator[tuple[int, str, Any]]:
    """Per sampling instant: odometry (true pose, the command in force as its velocity),
    the command, the eq. 10 error the robot computed, and its own clock's reading."""
    n = run.ticks[robot].num
    for i in range(len(n["t_true_s"])):
        t = ns_of(n["t_true_s"][i])
        x, y, th = n["x"][i], n["y"][i], n["theta"][i]
        v, w = n["v_cmd"][i], n["w_cmd"][i]
        if _finite(x, y, th):
            yield t, f"/{robot}/odom", rt.odometry(t, robot, x, y, th, v, w)
        if _finite(v, w):
            yield t, f"/{robot}/cmd_vel", rt.twist(v, w)
        e = (n["e_x"][i], n["e_y"][i], n["e_theta"][i])
        if _finite(*e):
            yield t, f"/{robot}/formation_error", rt.vector3_stamped(t, rt.base_link(robot), *e)
        if _finite(n["t_local_s"][i]):
            local = ns_of(n["t_local_s"][i])
            yield t, f"/{robot}/local_clock", rt.time_reference(t, local, robot)


def _plan_messages(run: RunData, robot: str) -> Iterator[tuple[int, str, Any]]:
    """Per published trajectory (the consecutive rows of ``plans/<robot>.csv`` with one
    instant's seq): a ``nav_msgs/Path`` stamped at the instant's true time ``t``, pose ``k``
    at ``t + k·δ`` (as the live bridge stamps ``/<robot>/plan``)."""
    assert run.plans is not None
    p = run.plans[robot]
    step = ns_of(run.scenario.period_s)
    k = p["k"]
    starts = [*np.flatnonzero(k == 0).tolist(), len(k)]  # checked: one run of k per instant
    for a, b in itertools.pairwise(starts):
        t = ns_of(p["t_true_s"][a])
        rows = [
            (t + int(k[i]) * step, float(p["x"][i]), float(p["y"][i]), float(p["theta"][i]))
            for i in range(a, b)
        ]
        yield t, f"/{robot}/plan", rt.path(t, rows)


# one colour per robot, cycled (Foxglove and RViz draw markers in their own colour)
_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16)]


def _colour(i: int, alpha: float) -> tuple[float, float, float, float]:
    return (*_PALETTE[i % len(_PALETTE)], alpha)


def _world_messages(run: RunData) -> Iterator[tuple[int, str, Any]]:
    """Per row of the world's grid: every robot's tf, its slot, a trail segment, and each
    follower's formation error as the world measures it."""
    robots = list(run.scenario.robots)
    links = run.scenario.links
    for k, t_s in enumerate(run.world_t_s):
        t = ns_of(t_s)
        now = {r: tuple(float(v) for v in run.poses[r][k]) for r in robots}
        slots = []
        for leader, f in links:  # in robot order, as their topics are
            cfg = run.scenario.robots[f]
            xd, yd, thd = desired_pose(*now[leader], cfg.rho_m or 0.0, cfg.phi_rad)
            d = 2.0 * cfg.radius_m
            i = robots.index(f)
            slots.append(
                rt.marker(t, "slots", i, rt.SPHERE, (xd, yd, thd), (d, d, 0.05), _colour(i, 0.4))
            )
            yield t, f"/{f}/formation_error_m", rt.float64(float(run.formation_error_m[f][k]))
        yield t, "/tf", rt.tf_message(t, now)
        yield t, "/slots", rt.marker_array(slots)
        if k > 0:
            segments = [
                rt.marker(
                    t,
                    f"trail/{r}",
                    k,
                    rt.LINE_STRIP,
                    (0.0, 0.0, 0.0),
                    (0.03, 0.0, 0.0),
                    _colour(i, 1.0),
                    [tuple(run.poses[r][k - 1][:2]), now[r][:2]],
                )
                for i, r in enumerate(robots)
            ]
            yield t, "/trails", rt.marker_array(segments)


def _obstacles(run: RunData) -> Any:
    markers = [
        rt.marker(
            0,
            "obstacles",
            i,
            rt.CYLINDER,
            (ob.x_m, ob.y_m, 0.0),
            (2.0 * ob.radius_m, 2.0 * ob.radius_m, 0.3),
            (0.5, 0.5, 0.5, 0.8),
        )
        for i, ob in enumerate(run.scenario.obstacles)
    ]
    return rt.marker_array(markers)


def run_messages(run: RunData) -> Iterator[tuple[int, str, Any]]:
    """Every message of the run as ``(t_ns, topic, message)``, in time order (ties in the
    order of :func:`scenario_topics`), stamped and logged in true time. Built as they are
    consumed (a merge of per-source streams, each already in that order), so a large
    fleet's run is never all in memory at once."""
    plans = run.plans is not None
    order = {t.name: i for i, t in enumerate(scenario_topics(run.scenario, plans))}
    events = sorted(run.events, key=lambda ev: ev["t_s"])  # a world notes some late
    sources = [
        iter([(0, "/obstacles", _obstacles(run))]),
        *(_tick_messages(run, robot) for robot in run.scenario.robots),
        *(_plan_messages(run, robot) for robot in run.scenario.robots if plans),
        _world_messages(run),
        ((ns_of(ev["t_s"]), "/events", rt.string(json.dumps(ev, separators=(",", ":"))))
         for ev in events),
    ]  # fmt: skip
    return heapq.merge(*sources, key=lambda m: (m[0], order[m[1]]))
