"""The slot reference: its geometry and error dynamics against numerical derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.agents.control.mpc import MpcController, MpcParams
from synform.agents.tracking_error import (
    error_rates,
    frame_error_rates,
    slot_frame,
    slot_pose,
    slot_twists,
    tracking_error,
)
from synform.sim_world.formation import desired_pose
from synform.sim_world.unicycle import step_pose

D = 0.2
H = 1e-6


def _random_pair(rng: np.random.Generator):
    follower = (*tuple(rng.uniform(-5, 5, 2)), rng.uniform(-math.pi, math.pi))
    leader = (*tuple(rng.uniform(-5, 5, 2)), rng.uniform(-math.pi, math.pi))
    v_i, w_i, v_j = rng.uniform(-2, 2, 3)
    w_j = rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 1.5)  # r = v/w stays well conditioned
    rho, phi = rng.uniform(0.5, 3), rng.uniform(-math.pi, math.pi)
    return follower, leader, v_i, w_i, v_j, w_j, rho, phi


def _slot_error(follower, leader, v_j, w_j, rho, phi, blend):
    return tracking_error(follower, slot_pose((*leader, v_j, w_j), rho, phi, blend), 0.0, 0.0, D)


@pytest.mark.parametrize("blend", [0.1, 5.0])  # 5 m/s: every draw is inside the blend band
@pytest.mark.parametrize("seed", range(20))
def test_frame_rates_are_the_time_derivative_of_the_slot_error(seed: int, blend: float) -> None:
    follower, leader, v_i, w_i, v_j, w_j, rho, phi = _random_pair(np.random.default_rng(seed))
    e0 = _slot_error(follower, leader, v_j, w_j, rho, phi, blend)
    e1 = _slot_error(
        step_pose(*follower, v_i, w_i, H),
        step_pose(*leader, v_j, w_j, H),
        v_j,
        w_j,
        rho,
        phi,
        blend,
    )
    numeric = [(b - a) / H for a, b in zip(e0, e1, strict=True)]
    _, v_s, u_s = slot_frame(v_j, w_j, rho, phi, blend)
    analytic = frame_error_rates(*e0, v_i, w_i, v_s, u_s, w_j, D)
    np.testing.assert_allclose(numeric, analytic, atol=1e-4)


@pytest.mark.parametrize("seed", range(20))
def test_eq11_is_the_frame_rates_of_the_eq5_frame(seed: int) -> None:
    follower, leader, v_i, w_i, v_j, w_j, rho, phi = _random_pair(np.random.default_rng(seed))
    e = tracking_error(follower, leader, rho, phi, D)
    a, b = v_j + rho * w_j * math.sin(phi), -rho * w_j * math.cos(phi)
    np.testing.assert_allclose(
        frame_error_rates(*e, v_i, w_i, a, b, w_j, D),
        error_rates(*e, v_i, w_i, v_j, w_j, rho, phi, D),
        atol=1e-12,
    )


@pytest.mark.parametrize("v_j, w_j", [(1.0, 0.25), (0.8, -0.3), (-1.0, 0.2), (0.0, 0.3)])
def test_zero_error_is_an_equilibrium_of_the_slot_reference_only(v_j: float, w_j: float) -> None:
    rho, phi = 2.0, math.radians(30)
    _, v_s, u_s = slot_frame(v_j, w_j, rho, phi, 0.1)
    assert u_s == pytest.approx(0.0, abs=1e-12)
    assert frame_error_rates(0.0, 0.0, 0.0, v_s, w_j, v_s, u_s, w_j, D) == pytest.approx(
        (0.0, 0.0, 0.0), abs=1e-12
    )
    # The paper's e = 0 drifts sideways at -ρ·ω·cos φ whatever the follower does.
    for v_i in np.linspace(-2, 2, 9):
        for w_i in np.linspace(-2, 2, 9):
            rates = error_rates(0.0, 0.0, 0.0, v_i, w_i, v_j, w_j, rho, phi, D)
            assert max(abs(r) for r in rates) >= 0.5 * abs(rho * w_j * math.cos(phi))


@pytest.mark.parametrize("seed", range(10))
def test_slot_heading_and_speed_are_those_of_the_slot_path(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    _, leader, _, _, v_j, w_j, rho, phi = _random_pair(rng)
    alpha, v_s, _ = slot_frame(v_j, w_j, rho, phi, 1e-3)
    if abs(v_j + rho * w_j * math.sin(phi)) < 1e-3:
        pytest.skip("inside the blend band")
    p0 = desired_pose(*leader, rho, phi)
    p1 = desired_pose(*step_pose(*leader, v_j, w_j, H), rho, phi)
    vel = ((p1[0] - p0[0]) / H, (p1[1] - p0[1]) / H)
    th_s = leader[2] + alpha
    assert math.hypot(*vel) == pytest.approx(abs(v_s), abs=1e-4)
    # Velocity along the slot heading (signed: a slot beyond the turn centre reverses).
    assert vel[0] * math.cos(th_s) + vel[1] * math.sin(th_s) == pytest.approx(v_s, abs=1e-4)
    assert abs(alpha) < math.pi / 2


def test_slot_heading_is_continuous_through_the_singular_case() -> None:
    # The forward speed a = v_j + ρ·ω·sin φ sweeps through 0 with the slot moving sideways
    # (b ≠ 0): the raw tangent flips by 180°, the blended heading moves smoothly through 0.
    rho, phi, w_j, blend = 2.0, math.radians(30), 0.5, 0.1
    vs = np.linspace(-0.8, -0.3, 3001)  # a = v_j + 0.5 from -0.3 to +0.2 m/s
    frames = np.array([slot_frame(v, w_j, rho, phi, blend) for v in vs])
    assert np.max(np.abs(np.diff(frames[:, 0]))) < 0.01  # α: no jump
    assert np.max(np.abs(np.diff(frames[:, 1]))) < 0.01  # v_s: no jump
    a = vs + rho * w_j * math.sin(phi)
    assert frames[np.argmin(np.abs(a)), 0] == pytest.approx(0.0, abs=1e-6)  # leader's heading
    outside = np.abs(a) >= blend
    assert np.allclose(frames[outside, 2], 0.0, atol=1e-12)  # exact outside the band
    # The slot at the centre of the turn stands still and turns with the leader.
    alpha, v_s, u_s = slot_frame(0.5, 0.5, 1.0, -math.pi / 2, blend)  # a = b = 0
    assert (alpha, v_s, u_s) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_slot_twists_reproduce_the_slot_path_on_a_circle() -> None:
    rho, phi, dt = 2.0, math.radians(-30), 0.1
    rows = [(0.3, -0.2, 0.4, 0.8, -0.3)]
    for _ in range(10):
        rows.append((*step_pose(*rows[-1][:3], 0.8, -0.3, dt), 0.8, -0.3))
    rows = np.array(rows)
    twists = slot_twists(rows, rho, phi, dt, 0.1)
    pose = slot_pose(tuple(rows[0]), rho, phi, 0.1)
    for k in range(10):
        assert twists[k, 1] == pytest.approx(0.0, abs=1e-12)
        pose = step_pose(*pose, twists[k, 0], twists[k, 2], dt)
        np.testing.assert_allclose(pose, slot_pose(tuple(rows[k + 1]), rho, phi, 0.1), atol=1e-9)


def test_slot_twists_spread_a_heading_step_over_the_period() -> None:
    rho, phi, dt = 2.0, math.radians(30), 0.1
    rows = np.array([(0.0, 0.0, 0.0, 1.0, 0.0), (0.1, 0.0, 0.0, 1.0, 0.25)])
    ((v_s, u_s, w_s),) = slot_twists(rows, rho, phi, dt, 0.1)
    alpha1 = slot_frame(1.0, 0.25, rho, phi, 0.1)[0]
    assert (v_s, u_s) == pytest.approx((1.0, 0.0))
    assert w_s == pytest.approx(alpha1 / dt)


@pytest.mark.parametrize("v_j, w_j", [(1.0, 0.25), (0.8, -0.3)])
def test_the_slot_mpc_holds_a_follower_at_rest_in_its_slot(v_j: float, w_j: float) -> None:
    # Zero error at the slot's velocity: the optimum is to keep it, cost zero.
    rho, phi = 2.0, math.radians(30)
    _, v_s, u_s = slot_frame(v_j, w_j, rho, phi, 0.1)
    mpc = MpcController(MpcParams(reference="slot", q_velocity=(0.5, 0.0)))
    sol = mpc.track((0.0, 0.0, 0.0), (v_s, w_j), np.tile([v_s, u_s, w_j], (10, 1)))
    assert sol.ok
    np.testing.assert_allclose(sol.commands, np.tile([v_s, w_j], (10, 1)), atol=1e-6)
    np.testing.assert_allclose(sol.errors, 0.0, atol=1e-6)
    # The paper's problem from the same state cannot keep its error at zero.
    paper = MpcController(MpcParams()).solve((0.0, 0.0, 0.0), (v_s, w_j), (v_j, w_j), rho, phi)
    assert np.max(np.abs(paper.errors)) > 1e-3
