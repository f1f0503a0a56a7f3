"""The root's reference path: the pose on it nearest the root (pure geometry)."""

from __future__ import annotations

import math

import pytest

from synform.agents.reference_path import path_pose
from synform.sim_world.unicycle import step_pose


def test_on_a_straight_path_the_pose_is_the_foot_of_the_perpendicular() -> None:
    origin = (1.0, 2.0, math.pi / 2)  # heading +y
    assert path_pose(origin, (1.5, 0.0), (3.0, 7.0)) == pytest.approx((1.0, 7.0, math.pi / 2))


@pytest.mark.parametrize(("v", "w"), [(1.0, 0.1), (1.0, -0.3), (-0.5, 0.2)])
def test_on_a_circle_every_point_the_reference_drives_through_is_its_own_nearest(v, w):
    pose = origin = (2.0, -1.0, 0.7)
    for _ in range(40):  # 4 s of the reference itself, one period at a time
        pose = step_pose(*pose, v, w, 0.1)
        x, y, th = path_pose(origin, (v, w), pose[:2])
        assert (x, y) == pytest.approx(pose[:2], abs=1e-9)
        assert math.cos(th - pose[2]) == pytest.approx(1.0)


def test_off_a_circle_the_pose_is_on_the_circle_towards_the_point() -> None:
    origin = (0.0, 0.0, 0.0)  # v/ω = 2: centre (0, 2)
    x, y, th = path_pose(origin, (1.0, 0.5), (0.0, 5.0))  # beyond the centre, straight up
    assert (x, y) == pytest.approx((0.0, 4.0))
    assert math.cos(th) == pytest.approx(-1.0)  # half way round, heading -x


def test_a_path_that_is_a_point_keeps_the_origin() -> None:
    assert path_pose((1.0, 1.0, 0.3), (0.0, 0.4), (5.0, 5.0)) == (1.0, 1.0, 0.3)
