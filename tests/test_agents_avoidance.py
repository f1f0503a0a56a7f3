"""The MPC's collision avoidance in isolation: where the predicted error puts the robot, and
the soft safety distance with the hard bounds kept."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from synform.agents.control.avoidance import frame_path, object_params, own_position
from synform.agents.control.mpc import MpcController, MpcParams
from synform.agents.tracking_error import slot_velocity, tracking_error
from synform.messages import Sensed
from synform.sim_world.unicycle import rollout


def _positions(errors: np.ndarray, frames: list, d: float) -> np.ndarray:
    return np.array(
        [
            [float(c) for c in own_position(ca.DM(e), f, d)]
            for e, f in zip(errors, frames, strict=True)
        ]
    )


@pytest.mark.parametrize("leader_velocity", [(1.0, 0.0), (1.0, 0.3), (0.4, -0.8)])
def test_the_position_the_predicted_error_implies_is_the_rollout_of_the_planned_commands(
    leader_velocity: tuple[float, float],
) -> None:
    """The avoidance penalty reads the robot's position off the predicted error; it must be
    where the planned commands really take the robot (up to the model's discretisation), for
    a solve that satisfies its dynamics (converged: a cold one needs more than the budget)."""
    p = MpcParams(max_iter=50)
    leader, pose, rho, phi = (3.0, 1.0, 0.4), (0.5, -1.0, 1.2), 1.0, 0.5
    error = tracking_error(pose, leader, rho, phi, p.d_m)
    sol = MpcController(p).solve(error, (0.5, 0.1), leader_velocity, rho, phi, pose[2])
    a, b = slot_velocity(*leader_velocity, rho, phi)
    twist = ca.DM([a, b, leader_velocity[1]])
    frames = frame_path(ca.DM(error), pose[2], p.d_m, [twist] * p.horizon, p.period_s)
    traj = rollout(pose, sol.commands, p.period_s)
    got = _positions(sol.errors, frames, p.d_m) + pose[:2]
    np.testing.assert_allclose(got, traj[:, :2], atol=1e-4)
    assert np.abs(got[0] - pose[:2]).max() < 1e-12


def _drive(p: MpcParams, sensed: tuple[Sensed, ...], steps: int) -> np.ndarray:
    """A robot tracking a slot that moves straight along y = 0 at 1 m/s, from 1 m behind it."""
    mpc = MpcController(p)
    pose, vel, poses = (-1.0, 0.0, 0.0), (1.0, 0.0), []
    for k in range(steps):
        leader = (1.0 * k * p.period_s, 0.0, 0.0)
        error = tracking_error(pose, leader, 1.0, 0.0, p.d_m)
        objects = object_params(pose, sensed, 0.2, p.safety_margin_m, p.avoid_slots)
        sol = mpc.solve(error, vel, (1.0, 0.0), 1.0, 0.0, pose[2], objects)
        vel = tuple(float(c) for c in sol.commands[0])
        pose = tuple(float(c) for c in rollout(pose, sol.commands[:1], p.period_s)[1, :3])
        poses.append((*pose, *vel))
    return np.array(poses)


def test_an_obstacle_on_the_path_is_passed_at_a_distance_within_the_hard_bounds() -> None:
    p = MpcParams()
    obstacle = Sensed(4.0, 0.5, 0.4)  # the straight path would overlap it by 0.1 m
    run = _drive(p, (obstacle,), 160)
    clearance = np.hypot(run[:, 0] - obstacle.x_m, run[:, 1] - obstacle.y_m) - 0.4 - 0.2
    assert clearance.min() > 0.1  # passes (soft: the margin may be cut, never the footprint)
    assert run[-1, 0] > 12.0 and abs(run[-1, 1]) < 0.02  # and is back on its line
    v = np.vstack([[1.0, 0.0], run[:, 3:]])
    assert np.abs(v[:, 0]).max() <= p.v_max_mps + 1e-6
    assert np.abs(v[:, 1]).max() <= p.w_max_radps + 1e-6
    acc = np.abs(np.diff(v, axis=0)) / p.period_s
    assert acc[:, 0].max() <= p.a_v_max_mps2 + 1e-6
    assert acc[:, 1].max() <= p.a_w_max_radps2 + 1e-6


def test_objects_out_of_reach_leave_the_plan_as_without_avoidance() -> None:
    p = MpcParams()
    far = (Sensed(4.0, 3.5, 0.4),)  # never within the safety distance of the straight path
    np.testing.assert_allclose(_drive(p, far, 40), _drive(p, (), 40), atol=1e-9)


def test_an_iterate_out_of_bounds_is_never_sent_it_is_judged_unconverged() -> None:
    """A solver that returns velocities far out of bounds (here a stand-in whose residuals
    say it did not converge): what the robot is sent is braking within the bounds, and it
    is counted, not clamped."""
    p = MpcParams()
    n_w = 5 * (p.horizon + 1) + 2 * p.horizon
    wild = np.random.default_rng(3).normal(0.0, 10.0, n_w)

    def solver(inputs):  # an NlpSolve: (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0)
        return wild.copy(), inputs[6], inputs[7], np.array([0.0, 0.0, 0.0])

    mpc = MpcController(p, compiled=(lambda: solver, "stand-in"))
    sol = mpc.solve((1.0, 0.5, 0.2), (1.9, -1.5), (1.0, 0.1), 1.0, 0.5)
    assert sol.outcome == "brake"  # the residuals are fine, its bounds are not
    assert mpc.counters["solver_unconverged"] == mpc.counters["solver_brakes"] == 1
    cmds = np.vstack([[1.9, -1.5], sol.commands])
    assert np.abs(cmds[:, 0]).max() <= p.v_max_mps and np.abs(cmds[:, 1]).max() <= p.w_max_radps
    acc = np.abs(np.diff(cmds, axis=0)) / p.period_s
    assert acc[:, 0].max() <= p.a_v_max_mps2 + 1e-9 and acc[:, 1].max() <= p.a_w_max_radps2 + 1e-9


def test_the_penalty_covers_only_the_avoidance_horizon_of_a_long_prediction() -> None:
    """N = 30 (3 s): an obstacle on the straight path that the robot reaches only after
    2 s is beyond the 1 s avoidance horizon and leaves the plan as without it; with the
    penalty over the whole prediction it bends the plan."""
    p = MpcParams(horizon=30)
    args = ((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0), 1.0, 0.0, 0.0)
    ahead = object_params((0.0, 0.0, 0.0), (Sensed(2.6, 0.0, 0.3),), 0.2, 0.3, p.avoid_slots)
    free = MpcController(p).solve(*args).commands
    near = MpcController(p).solve(*args, ahead).commands
    np.testing.assert_allclose(near, free, atol=1e-9)
    whole = MpcParams(horizon=30, avoid_horizon_s=3.0)
    assert np.abs(MpcController(whole).solve(*args, ahead).commands - free).max() > 1e-3
