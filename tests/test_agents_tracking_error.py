"""Eq. 10 (tracking error) and eq. 11 (its dynamics) agree along real unicycle motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.agents.tracking_error import error_rates, tracking_error
from synform.sim_world.formation import desired_pose, formation_error_m
from synform.sim_world.unicycle import step_pose


@pytest.mark.parametrize("seed", range(20))
def test_eq11_is_the_time_derivative_of_eq10(seed: int) -> None:
    rng = np.random.default_rng(seed)
    follower = (*tuple(rng.uniform(-5, 5, 2)), rng.uniform(-math.pi, math.pi))
    leader = (*tuple(rng.uniform(-5, 5, 2)), rng.uniform(-math.pi, math.pi))
    v_i, w_i, v_j, w_j = rng.uniform(-2, 2, 4)
    rho, phi, d = rng.uniform(0.5, 3), rng.uniform(-1.5, 1.5), 0.2
    h = 1e-6
    e0 = tracking_error(follower, leader, rho, phi, d)
    e1 = tracking_error(
        step_pose(*follower, v_i, w_i, h), step_pose(*leader, v_j, w_j, h), rho, phi, d
    )
    numeric = [(b - a) / h for a, b in zip(e0, e1, strict=True)]
    analytic = error_rates(*e0, v_i, w_i, v_j, w_j, rho, phi, d)
    np.testing.assert_allclose(numeric, analytic, atol=1e-4)


def test_error_vanishes_exactly_in_the_eq5_slot() -> None:
    leader = (1.0, 2.0, 0.7)
    slot = desired_pose(*leader, 2.0, math.radians(30))
    assert np.allclose(tracking_error(slot, leader, 2.0, math.radians(30), 0.2), 0.0, atol=1e-12)
    assert formation_error_m(slot[:2], leader, 2.0, math.radians(30)) == pytest.approx(0.0)


def test_error_is_expressed_in_the_follower_frame() -> None:
    # Follower at the origin facing +y, leader's slot 1 m ahead of it: e_x = +1, e_y = 0.
    leader = desired_pose(0.0, 0.0, math.pi / 2, -1.0, 0.0)  # slot 1 m in front of (0, 0)
    e_x, e_y, e_th = tracking_error((0.0, 0.0, math.pi / 2), (0.0, 1.0, math.pi / 2), 1.0, 0.0, 0.2)
    assert leader is not None
    assert (e_x, e_y, e_th) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    e_x, e_y, _ = tracking_error((0.0, 0.0, math.pi / 2), (0.0, 2.0, math.pi / 2), 1.0, 0.0, 0.2)
    assert (e_x, e_y) == pytest.approx((1.0, 0.0), abs=1e-12)
