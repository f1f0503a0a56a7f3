"""Alg. 1: one receding-horizon controller for the leader and for every follower.

The root robot tracks a *virtual leader* that moves with the reference ``(v_r, ω_r)``,
with ``ρ_d = φ_d = 0``; Alg. 1 puts it at the root's own pose, here it sits on the root's
reference path, nearest the root (``agents.reference_path``), so that the root returns to
its path after a detour; a follower tracks its leader's state
for this instant as its delay strategy (``agents.delay``) reconstructs it. Each tick:
pose (and what the robot's range sensor sees) -> leader state -> error (eq. 10) ->
controller (keeping its distance from what it senses) -> command, and the robot's own
predicted trajectory goes out as its message (Fig. 6). With the slot reference the error is
taken against the slot's own path, previewed over the horizon from the leader's predicted
rows (docs/control.md).

Pure: the caller passes the time, the measured pose and the received messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from synform.agents.control.avoidance import object_params
from synform.agents.control.io_linearization import IoLinearizationParams, io_linearization_command
from synform.agents.control.mpc import MpcController, MpcParams
from synform.agents.delay import DelayParams, LeaderEstimate, Status, make_leader_source
from synform.agents.delay.prediction import preview
from synform.agents.reference_path import path_pose
from synform.agents.tracking_error import slot_pose, slot_twists, tracking_error
from synform.messages import Received, Sensed, StateMsg
from synform.sim_world.unicycle import rollout


@dataclass(frozen=True)
class AgentSpec:
    """Everything one robot knows about its role (built from the scenario)."""

    robot_id: str
    leader_id: str | None  # None: the root
    rho_m: float = 0.0
    phi_rad: float = 0.0
    reference: tuple[float, float] = (0.0, 0.0)  # (v_r, ω_r), root only
    controller: str = "mpc"  # "mpc" | "io_linearization"
    delay_mode: str = "syn_point"
    mpc: MpcParams = field(default_factory=MpcParams)
    io: IoLinearizationParams = field(default_factory=IoLinearizationParams)
    delay: DelayParams = field(default_factory=lambda: DelayParams(0, 0, 0.1, 10))
    mpc_compiled: tuple[Any, str] | None = None  # the shell's compiled solver (MpcController)
    slot_blend_mps: float = 0.1  # slot reference: below this forward speed, leader's heading
    radius_m: float = 0.2  # own footprint (the MPC keeps it clear of what it senses)


@dataclass(frozen=True, slots=True)
class TickResult:
    command: tuple[float, float]  # (v, ω) to apply until the next tick
    message: StateMsg  # own predicted trajectory, for followers
    action: str  # "control" | "brake" (no usable leader data) | "hold" (naive)
    error: tuple[float, float, float] | None  # eq. 10 as this robot sees it
    estimate: LeaderEstimate | None  # None for the root
    solve_ms: float | None
    dropped: int  # inbox messages from anyone but this robot's leader


class UnifiedAgent:
    """The pure core of one robot. One instance per process (or per robot in sim)."""

    def __init__(
        self, spec: AgentSpec, epoch: int = 0, timer: Callable[[], float] | None = None
    ) -> None:
        """``timer`` (the shell's clock, e.g. ``time.perf_counter``) only measures solves."""
        self.spec = spec
        self.epoch = epoch
        self._mpc = (
            MpcController(spec.mpc, timer, spec.mpc_compiled) if spec.controller == "mpc" else None
        )
        self._source = (
            make_leader_source(spec.delay_mode, spec.delay) if spec.leader_id is not None else None
        )
        self.velocity = (0.0, 0.0)  # the command currently applied (v_i, ω_i)
        self._origin: tuple[float, float, float] | None = None  # root: where its path starts
        self.solver_failures = 0

    @property
    def counters(self) -> dict[str, int]:
        out = dict(self._source.counters) if self._source is not None else {}
        if self._mpc is not None:
            out.update(self._mpc.counters)
        return out

    @property
    def leader_epoch(self) -> int | None:
        """The leader epoch this robot's estimates come from (None: the root, or none yet)."""
        return self._source.epoch if self._source is not None else None

    @property
    def retired_epochs(self) -> int:
        """Retired leader epochs remembered (bounded by the leader source)."""
        return self._source.retired if self._source is not None else 0

    def tick(
        self,
        step: int,
        local_time_s: float,
        pose: tuple[float, float, float],
        inbox: Sequence[Received] = (),
        sensed: Sequence[Sensed] = (),
    ) -> TickResult:
        """One sampling instant; ``sensed`` is what the range sensor sees now."""
        spec = self.spec
        n, dt = spec.mpc.horizon, spec.mpc.period_s
        assert all(math.isfinite(c) for c in pose), "shells pass only validated, finite poses"
        estimate = None
        dropped = 0
        if spec.leader_id is None:  # Alg. 1's virtual leader, on the reference path
            if self._origin is None:
                self._origin = pose
            leader = np.array([*path_pose(self._origin, spec.reference, pose[:2]), *spec.reference])
            rho, phi = 0.0, 0.0
        else:
            mine = [r for r in inbox if r.msg.sender == spec.leader_id]
            dropped = len(inbox) - len(mine)
            assert self._source is not None
            estimate = self._source.tick(step, local_time_s, mine)
            leader = estimate.state
            rho, phi = spec.rho_m, spec.phi_rad

        error = None
        solve_ms = None
        if leader is None:
            hold = estimate is not None and estimate.status is Status.HOLD
            action = "hold" if hold else "brake"
            commands = self._hold(n) if hold else self._brake(n)
        else:
            action = "control"
            if self._mpc is not None and spec.mpc.reference == "slot":
                error, commands, solve_ms = self._track(pose, leader, estimate, rho, phi, sensed)
            else:
                leader_pose = (float(leader[0]), float(leader[1]), float(leader[2]))
                leader_vel = (float(leader[3]), float(leader[4]))
                error = tracking_error(pose, leader_pose, rho, phi, spec.mpc.d_m)
                commands, solve_ms = self._control(
                    pose, leader_pose, leader_vel, error, rho, phi, sensed
                )
            if commands is None:
                action, commands = "brake", self._brake(n)

        v0, w0 = commands[0].tolist()
        self.velocity = (v0, w0)
        msg = StateMsg(
            sender=spec.robot_id,
            epoch=self.epoch,
            seq=step,
            stime_s=local_time_s,
            period_s=dt,
            traj=rollout(pose, commands, dt),
        )
        return TickResult(self.velocity, msg, action, error, estimate, solve_ms, dropped)

    def _objects(self, pose, sensed):
        """The controller's view of what the range sensor sees (``avoidance``); None when
        it sees nothing, which the controller holds ready (most instants of most robots)."""
        if not sensed:
            return None
        p = self.spec.mpc
        return object_params(pose, sensed, self.spec.radius_m, p.safety_margin_m, p.avoid_slots)

    def _track(self, pose, leader, estimate, rho, phi, sensed):
        """The slot reference: the error against the slot's pose and the slot's path over
        the horizon, from the leader's predicted rows (the root: its constant reference)."""
        spec, p, d = self.spec, self.spec.mpc, self.spec.delay
        if estimate is None or estimate.traj is None:
            traj, ahead = leader[None, :], 0.0
        else:
            traj, ahead = estimate.traj, estimate.ahead_steps
        rows = preview(traj, ahead, p.period_s, p.horizon, d.max_ahead_steps, d.stop_steps)
        target = slot_pose(tuple(rows[0]), rho, phi, spec.slot_blend_mps)
        error = tracking_error(pose, target, 0.0, 0.0, p.d_m)
        twists = slot_twists(rows, rho, phi, p.period_s, spec.slot_blend_mps)
        assert self._mpc is not None
        sol = self._mpc.track(error, self.velocity, twists, pose[2], self._objects(pose, sensed))
        return (error, *self._checked(sol))

    def _checked(self, sol):
        """``(commands, solve_ms)``; commands None (the caller brakes) if not finite."""
        if not all(math.isfinite(c) for row in sol.commands.tolist() for c in row):
            self.solver_failures += 1
            return None, sol.solve_ms
        return sol.commands, sol.solve_ms

    def _control(self, pose, leader_pose, leader_vel, error, rho, phi, sensed):
        spec = self.spec
        if self._mpc is not None:
            objects = self._objects(pose, sensed)
            sol = self._mpc.solve(error, self.velocity, leader_vel, rho, phi, pose[2], objects)
            return self._checked(sol)
        v, w = io_linearization_command(pose, leader_pose, leader_vel, rho, phi, spec.io)
        # Eq. 31 has no prediction: assume the command is kept over the horizon.
        return np.tile([v, w], (spec.mpc.horizon, 1)), None

    def tick_without_pose(
        self, step: int, local_time_s: float, inbox: Sequence[Received] = (), brake: bool = True
    ) -> LeaderEstimate | None:
        """No pose this instant: no error, no control, no message -- but the leader source
        still takes what arrived and advances one instant (Alg. 2/3's ``idx`` stays aligned
        with the sampling instants), and with ``brake`` the robot decelerates one period
        within its bounds (the same safe stop as ``brake``; read ``velocity``)."""
        estimate = None
        if self._source is not None:
            mine = [r for r in inbox if r.msg.sender == self.spec.leader_id]
            estimate = self._source.tick(step, local_time_s, mine)
        if brake:
            v, w = self._brake(1)[0]
            self.velocity = (float(v), float(w))
        return estimate

    def _hold(self, n: int) -> np.ndarray:
        return np.tile(self.velocity, (n, 1))

    def _brake(self, n: int) -> np.ndarray:
        """Decelerate to a stop within the acceleration bounds (the safe state)."""
        p = self.spec.mpc
        dv, dw = p.a_v_max_mps2 * p.period_s, p.a_w_max_radps2 * p.period_s
        out = np.empty((n, 2))
        v, w = self.velocity
        for k in range(n):
            v = float(np.sign(v) * max(abs(v) - dv, 0.0))
            w = float(np.sign(w) * max(abs(w) - dw, 0.0))
            out[k] = (v, w)
        return out
