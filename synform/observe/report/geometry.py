"""Scenario geometry the pictures share (pure)."""

from __future__ import annotations

import math

from synform.scenario.schema import Scenario
from synform.sim_world.unicycle import step_pose

Pose = tuple[float, float, float]


def root_robot(scn: Scenario) -> str:
    return next(rid for rid, r in scn.robots.items() if r.leader is None)


def reference_path(scn: Scenario, duration_s: float, step_s: float = 0.25) -> list[Pose]:
    """The root's ideal path: its initial pose carried along by ``(v_r, ω_r)`` (Alg. 1)."""
    root = scn.robots[root_robot(scn)]
    assert root.reference is not None, "a validated scenario's root has a reference"
    pose: Pose = (root.pose.x_m, root.pose.y_m, math.radians(root.pose.theta_deg))
    out = [pose]
    for _ in range(max(1, math.ceil(duration_s / step_s))):
        pose = step_pose(*pose, root.reference.v_mps, root.reference.w_radps, step_s)
        out.append(pose)
    return out
