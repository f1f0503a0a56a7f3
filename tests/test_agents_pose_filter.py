"""The pose filter (agents/pose_filter.py): it smooths a noisy pose without lagging the
motion the commands explain, rejects outliers, and starts over after a long gap."""

from __future__ import annotations

import math

import numpy as np

from synform.agents.pose_filter import PoseFilter, PoseFilterParams
from synform.sim_world.unicycle import step_pose

DT = 0.1
COMMAND = (1.5, 0.1)


def _track(n: int, sigma: float, seed: int = 1, outlier_at: int | None = None):
    """True poses of a robot under COMMAND, its measurements (σ on x, y and θ) and the
    filtered poses."""
    rng = np.random.default_rng(seed)
    f = PoseFilter(PoseFilterParams(sigma_xy_m=sigma, sigma_theta_rad=sigma), DT)
    pose, cmd = (0.0, 0.0, 0.0), (0.0, 0.0)
    truth, meas, filt = [], [], []
    for k in range(n):
        z = tuple(np.array(pose) + sigma * rng.standard_normal(3))
        if k == outlier_at:
            z = (z[0] + 1.0, z[1], z[2])
        truth.append(pose)
        meas.append(z)
        filt.append(f.update(k, z, cmd))  # cmd: what was applied since the last instant
        cmd = COMMAND
        pose = step_pose(*pose, *cmd, DT)
    return np.array(truth), np.array(meas), np.array(filt), f


def _rms_xy(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


def test_the_filter_at_least_halves_the_position_and_heading_error() -> None:
    truth, meas, filt, f = _track(600, 0.01)
    tail = slice(100, None)  # past the filter's start-up
    assert _rms_xy(filt[tail], truth[tail]) < 0.5 * _rms_xy(meas[tail], truth[tail])
    th_f = np.sqrt(np.mean((filt[tail, 2] - truth[tail, 2]) ** 2))
    th_m = np.sqrt(np.mean((meas[tail, 2] - truth[tail, 2]) ** 2))
    assert th_f < 0.5 * th_m
    assert f.velocity == COMMAND and f.rejected == 0


def test_an_outlier_is_rejected_and_counted() -> None:
    truth, _, filt, f = _track(200, 0.01, outlier_at=150)
    assert f.rejected == 1
    assert math.dist(filt[150, :2], truth[150, :2]) < 0.03


def test_a_long_gap_starts_the_filter_over_from_the_measurement() -> None:
    f = PoseFilter(PoseFilterParams(), DT)
    f.update(0, (0.0, 0.0, 0.0), (0.0, 0.0))
    f.update(1, (0.01, 0.0, 0.0), (0.1, 0.0))
    assert f.update(40, (3.0, 2.0, 1.0), (0.1, 0.0)) == (3.0, 2.0, 1.0)


def test_a_heading_that_crosses_pi_is_followed_without_a_jump() -> None:
    f = PoseFilter(PoseFilterParams(), DT)
    f.update(0, (0.0, 0.0, math.pi - 0.01), (0.0, 0.0))
    _, _, th = f.update(1, (0.0, 0.0, -math.pi + 0.01), (0.0, 0.2))
    assert abs(math.remainder(th - math.pi, math.tau)) < 0.03


def test_a_filter_that_rejects_every_measurement_starts_over_from_the_third() -> None:
    f = PoseFilter(PoseFilterParams(), DT)
    f.update(0, (0.0, 0.0, 0.0), (0.0, 0.0))
    moved = (2.0, 0.0, 0.0)  # the robot was carried off: no model explains it
    f.update(1, moved, (0.0, 0.0))
    f.update(2, moved, (0.0, 0.0))
    assert f.rejected == 2
    assert f.update(3, moved, (0.0, 0.0)) == moved
