"""The Fig. 5 receding-horizon controller and the eq. 31 baseline, in isolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.agents.control.io_linearization import IoLinearizationParams, io_linearization_command
from synform.agents.control.mpc import MpcController, MpcParams
from synform.agents.tracking_error import tracking_error
from synform.sim_world.formation import formation_error_m
from synform.sim_world.unicycle import step_pose

CONVERGED = MpcParams(max_iter=50, iter_budget=50)  # one cold solve to convergence: the NLP


@pytest.fixture(scope="module")
def mpc() -> MpcController:
    return MpcController(CONVERGED)


@pytest.mark.parametrize(
    ("params", "outcome"),
    [(CONVERGED, "converged"), (MpcParams(), "converged"), (MpcParams(iter_budget=3), "brake")],
    ids=["converged", "shipped_budget", "one_call"],
)
def test_mpc_respects_velocity_and_acceleration_bounds(params: MpcParams, outcome: str) -> None:
    """A cold far start: solved within a large or the shipped budget (its continuations),
    and with one call of three iterations not, so the robot brakes; the commands keep the
    bounds in every case, with nothing clamped."""
    p = params
    sol = MpcController(p).solve((8.0, -6.0, 2.0), (0.0, 0.0), (1.0, 0.1), 1.0, math.pi / 6)
    assert sol.outcome == outcome
    assert np.isfinite(sol.commands).all()
    cmds = np.vstack([[0.0, 0.0], sol.commands])
    assert np.all(np.abs(cmds[:, 0]) <= p.v_max_mps + 1e-6)
    assert np.all(np.abs(cmds[:, 1]) <= p.w_max_radps + 1e-6)
    acc = np.diff(cmds, axis=0) / p.period_s
    assert np.all(np.abs(acc[:, 0]) <= p.a_v_max_mps2 + 1e-6)
    assert np.all(np.abs(acc[:, 1]) <= p.a_w_max_radps2 + 1e-6)
    assert sol.errors.shape == (p.horizon + 1, 3)
    assert sol.commands.shape == (p.horizon, 2)


def test_mpc_drives_the_error_down_in_closed_loop() -> None:
    mpc = MpcController(MpcParams())
    rho, phi = 1.0, math.pi / 6
    leader, follower, vel = (0.0, 0.0, math.pi / 4), (0.0, -8.0, 0.0), (0.0, 0.0)
    for _ in range(300):
        e = tracking_error(follower, leader, rho, phi, 0.2)
        sol = mpc.solve(e, vel, (1.0, 0.0), rho, phi)
        vel = tuple(sol.commands[0])
        follower = step_pose(*follower, *vel, 0.1)
        leader = step_pose(*leader, 1.0, 0.0, 0.1)
    assert formation_error_m(follower[:2], leader, rho, phi) < 0.01


def test_mpc_ipopt_and_sqp_agree(mpc: MpcController) -> None:
    ipopt = MpcController(MpcParams(solver="ipopt"))
    args = ((1.0, 0.5, 0.2), (0.5, 0.0), (1.0, 0.1), 1.0, 0.5)
    np.testing.assert_allclose(mpc.solve(*args).commands, ipopt.solve(*args).commands, atol=1e-4)


def test_unknown_solver_is_named() -> None:
    with pytest.raises(ValueError, match="controller.solver"):
        MpcController(MpcParams(solver="magic"))


def test_io_linearization_jumps_then_converges_on_a_line() -> None:
    rho, phi = 1.0, -math.pi / 6
    leader, follower = (0.0, 0.0, math.pi / 4), (-8.0, 0.0, math.pi / 2)
    first = io_linearization_command(
        follower, leader, (1.0, 0.0), rho, phi, IoLinearizationParams()
    )
    assert abs(first[1]) > 2.0  # an unconstrained jump from rest
    for _ in range(300):
        cmd = io_linearization_command(
            follower, leader, (1.0, 0.0), rho, phi, IoLinearizationParams()
        )
        follower = step_pose(*follower, *cmd, 0.1)
        leader = step_pose(*leader, 1.0, 0.0, 0.1)
    assert formation_error_m(follower[:2], leader, rho, phi) < 1e-3
