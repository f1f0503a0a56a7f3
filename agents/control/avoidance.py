"""Collision avoidance inside the receding-horizon controller (beyond the paper, which leaves
obstacles to future work and prefers them in the controller).

The MPC's predicted tracking error also fixes where the robot will be: the reference frame's
path over the horizon follows from the parameters alone (its pose now from the current error,
then its twist of each period), and eq. 10 inverted at each step puts the robot relative to
it. So the position costs no states of its own (it is a function of that step's error) and
the NLP keeps the size and structure of the controller without avoidance. For each of the
``slots`` nearest sensed objects the cost adds a soft constraint: a penalty on how far the
predicted footprints come inside a safety distance,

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


def _rot(th: ca.SX, x: ca.SX, y: ca.SX) -> tuple[ca.SX, ca.SX]:
    return ca.cos(th) * x - ca.sin(th) * y, ca.sin(th) * x + ca.cos(th) * y


def frame_path(
    e0: ca.SX, heading: ca.SX, d: ca.SX, twists: Sequence[ca.SX], dt: float
) -> list[tuple[ca.SX, ca.SX, ca.SX]]:
    """The reference frame's pose ``(x, y, θ)`` at each step of the horizon, relative to the
    robot's position now: from the current error ``e0`` (eq. 10 inverted at the robot's
    ``heading``), moved by its body twist ``(v, u, ω)`` of each period on an arc, as the
    robot's own motion. Only parameters: constants for the solver."""
    th = heading + e0[2]
    rx, ry = _rot(heading, e0[0], e0[1])
    x = rx - d * ca.cos(th) + d * ca.cos(heading)
    y = ry - d * ca.sin(th) + d * ca.sin(heading)
    out = [(x, y, th)]
    for v, u, w in ((t[0], t[1], t[2]) for t in twists):
        half = 0.5 * w * dt
        arc = dt * (1 - half**2 / 6 + half**4 / 120)  # dt·sin(h)/h: the chord of the arc
        dx, dy = _rot(th + half, v * arc, u * arc)
        x, y, th = x + dx, y + dy, th + w * dt
        out.append((x, y, th))
    return out


def own_position(e: ca.SX, frame: tuple[ca.SX, ca.SX, ca.SX], d: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Where error ``e`` against ``frame`` puts the robot (eq. 10 inverted), in the frame
    of :func:`frame_path`."""
    x_d, y_d, th_d = frame
    th = th_d - e[2]
    rx, ry = _rot(th, e[0], e[1])
    return x_d + d * ca.cos(th_d) - d * ca.cos(th) - rx, y_d + d * ca.sin(th_d) - d * ca.sin(
        th
    ) - ry


def avoidance_gaps(px: ca.SX, py: ca.SX, k: int, objects: ca.SX, dt: float, slots: int) -> ca.SX:
    """How far predicted position ``(px, py)`` at step ``k`` is inside each slot's safety
    distance (negative: outside)."""
    gaps = []
    for j in range(slots):
        ox, oy, vx, vy, reach = (objects[NO * j + i] for i in range(NO))
        dist = ca.sqrt((px - ox - k * dt * vx) ** 2 + (py - oy - k * dt * vy) ** 2 + 1e-9)
        gaps.append(reach - dist)
    return ca.vertcat(*gaps)
