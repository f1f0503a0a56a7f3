"""Exact unicycle motion under a zero-order-hold command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.sim_world.unicycle import rollout, step_pose
from synform.sim_world.world import World


def _euler(pose, v, w, dt, n=200_000):
    x, y, th = pose
    h = dt / n
    for _ in range(n):
        x += v * math.cos(th) * h
        y += v * math.sin(th) * h
        th += w * h
    return x, y, th


@pytest.mark.parametrize(
    ("v", "w"), [(1.0, 0.0), (1.5, 0.1), (-0.7, 2.0), (0.0, -1.0), (1.0, 1e-12)]
)
def test_step_matches_fine_integration(v: float, w: float) -> None:
    pose = (0.3, -1.2, 0.8)
    np.testing.assert_allclose(step_pose(*pose, v, w, 1.3), _euler(pose, v, w, 1.3), atol=1e-4)


def test_full_circle_returns_home() -> None:
    x, y, th = step_pose(1.0, 2.0, 0.5, 1.0, 0.5, 2 * math.pi / 0.5)
    assert (x, y) == pytest.approx((1.0, 2.0), abs=1e-9)
    assert th == pytest.approx(0.5 + 2 * math.pi)


def test_rollout_rows_are_pose_then_command() -> None:
    cmds = np.array([[1.0, 0.0], [1.0, 0.5], [0.5, 0.5]])
    traj = rollout((0.0, 0.0, 0.0), cmds, 0.1)
    assert traj.shape == (4, 5)
    assert traj[1, :3] == pytest.approx((0.1, 0.0, 0.0))
    assert traj[3, 3:] == pytest.approx((0.5, 0.5))  # the last command is kept


def test_world_applies_commands_from_their_time_on() -> None:
    world = World({"r": (0.0, 0.0, 0.0)})
    world.apply("r", 0.0, (1.0, 0.0))
    world.apply("r", 1.0, (0.0, 0.0))
    assert world.pose_at("r", 5.0) == pytest.approx((1.0, 0.0, 0.0))
