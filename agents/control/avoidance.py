"""Collision avoidance inside the receding-horizon controller (beyond the paper, which leaves
obstacles to future work and prefers them in the controller).

The MPC also predicts the robot's own position over its horizon (relative to where it is
now) and, for each of the ``slots`` nearest sensed objects, adds a soft constraint: a
penalty on how far the predicted footprints come inside a safety distance,

    J_avoid = w · Σ_k Σ_j max(0, s_j − ‖p_k − o_j − k·δ·u_j‖)²,   s_j = r_j + r_self + margin,

with each object ``o_j`` moving at its sensed velocity ``u_j`` (a constant-velocity
prediction; obstacles have ``u_j = 0``). A penalty rather than a hard constraint, so an
object that is already too near never makes the problem infeasible; the velocity and
acceleration bounds stay hard.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from synform.messages import Sensed

NO = 5  # parameters per object slot: x, y (relative to the robot), vx, vy, safety distance
_FAR_M = 1e4  # where an unused slot sits (its safety distance is 0: never active)


def object_params(
    pose: tuple[float, float, float],
    sensed: Sequence[Sensed],
    radius_m: float,
    margin_m: float,
    slots: int,
) -> np.ndarray:
    """The controller's object parameters: the ``slots`` nearest of ``sensed`` (by surface
    distance), positions relative to the robot; unused slots far away and inactive.

    An object straight ahead pulls a robot equally to either side, and the optimum is often
    to stop in front of it. So each disc is widened, by its own safety distance, on the side
    away from the one the robot passes on (it still contains the true disc): the robot keeps
    right of what is ahead or to its left, and left of what is to its right. Two robots
    meeting head on both keep right and pass each other."""
    x, y, th = pose
    near = sorted(sensed, key=lambda s: math.hypot(s.x_m - x, s.y_m - y) - s.radius_m)
    out = np.tile([_FAR_M, _FAR_M, 0.0, 0.0, 0.0], slots)
    left = (-math.sin(th), math.cos(th))
    for j, s in enumerate(near[:slots]):
        dx, dy = s.x_m - x, s.y_m - y
        reach = s.radius_m + radius_m + margin_m
        side = 1.0 if dx * left[0] + dy * left[1] >= 0.0 else -1.0  # pass right: widen left
        cx, cy = dx + side * reach * left[0], dy + side * reach * left[1]
        out[NO * j : NO * (j + 1)] = (cx, cy, s.vx_mps, s.vy_mps, 2.0 * reach)
    return out


def avoidance_cost(px: ca.SX, py: ca.SX, k: int, objects: ca.SX, dt: float, slots: int) -> ca.SX:
    """Unweighted penalty of predicted position ``(px, py)`` at step ``k`` against every slot."""
    cost = 0
    for j in range(slots):
        ox, oy, vx, vy, reach = (objects[NO * j + i] for i in range(NO))
        gap = reach - ca.sqrt((px - ox - k * dt * vx) ** 2 + (py - oy - k * dt * vy) ** 2 + 1e-9)
        cost += ca.fmax(gap, 0) ** 2
    return cost
