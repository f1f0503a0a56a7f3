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

The controller and the leader estimator are plugins (``agents.plugin_contract``): the
built-ins are named ("mpc", "io_linearization"; the five delay modes), a user's come as
factories the shell resolved from the scenario (``controller_factory``, ``estimator_factory``).

Pure: the caller passes the time, the measured pose and the received messages.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from synform.agents.control.io_linearization import IoLinearization, IoLinearizationParams
from synform.agents.control.mpc import MpcParams
from synform.agents.control.mpc_plugin import MpcPlugin
from synform.agents.delay import DelayParams, LeaderEstimate, Status, make_leader_source
from synform.agents.plugin_contract import (
    Bounds,
    Controller,
    ControllerSetup,
    ControlOutput,
    ControlView,
    LeaderEstimator,
    leader_preview,
    make_view,
)
from synform.agents.reference_path import path_pose
from synform.agents.tracking_error import slot_pose, tracking_error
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
    controller: str = "mpc"  # "mpc" | "io_linearization" | a plugin's name (its factory below)
    delay_mode: str = "syn_point"  # a delay mode (agents.delay) | a plugin's name
    mpc: MpcParams = field(default_factory=MpcParams)
    io: IoLinearizationParams = field(default_factory=IoLinearizationParams)
    delay: DelayParams = field(default_factory=lambda: DelayParams(0, 0, 0.1, 10))
    mpc_compiled: tuple[Any, str] | None = None  # the shell's compiled solver (MpcController)
    slot_blend_mps: float = 0.1  # slot reference: below this forward speed, leader's heading
    radius_m: float = 0.2  # own footprint (the MPC keeps it clear of what it senses)
    # A plugin's factory with its params bound (the shell resolved it): ``f(setup)``, ``f(delay)``
    controller_factory: Callable[[ControllerSetup], Controller] | None = None
    estimator_factory: Callable[[DelayParams], LeaderEstimator] | None = None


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
    """The pure core of one robot. One instance per process (or per robot in sim).

    It calls its controller only through :class:`~agents.plugin_contract.Controller` and
    its leader estimator only through :class:`~agents.plugin_contract.LeaderEstimator`. An
    exception raised by either is this robot's safe stop from then on (it brakes within its
    bounds and calls neither again); the first traceback is kept in ``plugin_traceback``.
    A command or plan that is not finite is refused (``solver_failures``): the robot brakes
    that instant, as it does for a non-finite message.
    """

    def __init__(
        self, spec: AgentSpec, epoch: int = 0, timer: Callable[[], float] | None = None
    ) -> None:
        """``timer`` (the shell's clock, e.g. ``time.perf_counter``) only measures solves."""
        self.spec = spec
        self.epoch = epoch
        self.controller: Controller = make_controller(spec, timer)
        self._source: LeaderEstimator | None = (
            make_estimator(spec) if spec.leader_id is not None else None
        )
        self._bounds = spec_bounds(spec.mpc)
        self._plugin_estimator = spec.estimator_factory is not None  # built-ins: finite by design
        self.velocity = (0.0, 0.0)  # the command currently applied (v_i, ω_i)
        self._origin: tuple[float, float, float] | None = None  # root: where its path starts
        self.solver_failures = 0  # controller outputs refused as not finite
        self.plugin_errors = 0  # exceptions raised by the controller or the estimator
        self.plugin_traceback: str | None = None  # the first one's

    @property
    def counters(self) -> dict[str, int]:
        """The estimator's and the controller's counters, and ``plugin_errors`` once non-zero."""
        out = _reported(self._source) if self._source is not None else {}
        out.update(_reported(self.controller))
        if self.plugin_errors:
            out["plugin_errors"] = self.plugin_errors
        return out

    @property
    def leader_epoch(self) -> int | None:
        """The leader epoch this robot's estimates come from (None: the root, or none yet)."""
        return self._source.epoch if self._source is not None else None

    @property
    def retired_epochs(self) -> int:
        """Retired leader epochs remembered (bounded by the leader source)."""
        return getattr(self._source, "retired", 0)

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
            estimate = self._estimate(step, local_time_s, mine)
            leader = estimate.state if estimate is not None else None
            rho, phi = spec.rho_m, spec.phi_rad

        error = None
        solve_ms = None
        if leader is None or self.plugin_traceback is not None:  # (a failed plugin: no estimate)
            hold = estimate is not None and estimate.status is Status.HOLD
            action = "hold" if hold else "brake"
            commands = self._hold(n) if hold else self._brake(n)
        else:
            action = "control"
            view = self._view(step, local_time_s, pose, leader, estimate, rho, phi, sensed)
            error = view.error
            commands, solve_ms = self._control(view)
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

    def _view(
        self,
        step: int,
        local_time_s: float,
        pose: tuple[float, float, float],
        leader: np.ndarray,
        estimate: LeaderEstimate | None,
        rho: float,
        phi: float,
        sensed: Sequence[Sensed],
    ) -> ControlView:
        """The controller's view; the error is eq. 10 against the slot the reference sets:
        eq. 5's pose ("paper"), or the slot's own pose from the leader's rows ("slot")."""
        spec, p = self.spec, self.spec.mpc
        if estimate is None or estimate.traj is None:
            traj, ahead = leader[None, :], 0.0
        else:
            traj, ahead = estimate.traj, estimate.ahead_steps
        lead = tuple(leader.tolist())
        rows = None
        if p.reference == "slot":
            rows = leader_preview(traj, ahead, p.period_s, p.horizon, spec.delay)
            target = slot_pose(tuple(rows[0]), rho, phi, spec.slot_blend_mps)
            error = tracking_error(pose, target, 0.0, 0.0, p.d_m)
        else:
            error = tracking_error(pose, lead[:3], rho, phi, p.d_m)
        return make_view(
            step=step,
            local_time_s=local_time_s,
            pose=pose,
            velocity=self.velocity,
            leader=lead,
            rho_m=rho,
            phi_rad=phi,
            d_m=p.d_m,
            error=error,
            sensed=tuple(sensed),
            bounds=self._bounds,
            period_s=p.period_s,
            horizon=p.horizon,
            estimate=estimate,
            _traj=traj,
            _ahead_steps=ahead,
            _delay=spec.delay,
            _rows=rows,
        )

    def _control(self, view: ControlView) -> tuple[np.ndarray | None, float | None]:
        """The controller's ``(commands, solve_ms)``; commands None (the caller brakes) if
        it raised or its output is not finite."""
        try:
            out = self.controller.control(view)
            commands = _commands(out, view.horizon)
        except Exception:  # the plugin's fault, whatever it is: this robot stops safely
            self._plugin_failed("controller")
            return None, None
        if not np.isfinite(commands).all():
            self.solver_failures += 1
            return None, out.solve_ms
        return commands, out.solve_ms

    def _estimate(
        self, step: int, local_time_s: float, mine: list[Received]
    ) -> LeaderEstimate | None:
        """The estimator's estimate (None once it has raised: the robot stops safely)."""
        if self.plugin_traceback is not None:
            return None
        assert self._source is not None
        try:
            est = self._source.tick(step, local_time_s, mine)
            return _checked_estimate(est) if self._plugin_estimator else est
        except Exception:  # the plugin's fault, whatever it is: this robot stops safely
            self._plugin_failed("leader estimator")
            return None

    def _plugin_failed(self, role: str) -> None:
        self.plugin_errors += 1
        if self.plugin_traceback is None:
            self.plugin_traceback = f"{self.spec.robot_id}'s {role}: {traceback.format_exc()}"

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
            estimate = self._estimate(step, local_time_s, mine)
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


def spec_bounds(p: MpcParams) -> Bounds:
    return Bounds(p.v_max_mps, p.w_max_radps, p.a_v_max_mps2, p.a_w_max_radps2)


def controller_setup(spec: AgentSpec, timer: Callable[[], float] | None = None) -> ControllerSetup:
    """What ``spec``'s controller is built with."""
    p = spec.mpc
    return ControllerSetup(
        robot_id=spec.robot_id,
        leader_id=spec.leader_id,
        rho_m=spec.rho_m,
        phi_rad=spec.phi_rad,
        period_s=p.period_s,
        horizon=p.horizon,
        d_m=p.d_m,
        bounds=spec_bounds(p),
        radius_m=spec.radius_m,
        reference=p.reference,
        timer=timer,
    )


def make_controller(spec: AgentSpec, timer: Callable[[], float] | None = None) -> Controller:
    """``spec``'s controller: its plugin factory's, or a built-in by name."""
    setup = controller_setup(spec, timer)
    if spec.controller_factory is not None:
        return spec.controller_factory(setup)
    if spec.controller == "mpc":
        return MpcPlugin(setup, spec.mpc, spec.mpc_compiled, spec.slot_blend_mps)
    if spec.controller == "io_linearization":
        return IoLinearization(setup, spec.io.k1, spec.io.k2)
    raise ValueError(f"controller: unknown controller {spec.controller!r} and no factory")


def make_estimator(spec: AgentSpec) -> LeaderEstimator:
    """``spec``'s leader estimator: its plugin factory's, or a delay mode by name."""
    if spec.estimator_factory is not None:
        return spec.estimator_factory(spec.delay)
    return make_leader_source(spec.delay_mode, spec.delay)


PLUGIN_COUNTERS_MAX = 32  # a plugin's counters reported (telemetry carries at most 64)


def _reported(plugin: object) -> dict[str, int]:
    """A plugin's ``counters`` as telemetry carries them: str names, int values, at most
    :data:`PLUGIN_COUNTERS_MAX` (others are not reported)."""
    counters = getattr(plugin, "counters", None)
    if not isinstance(counters, Mapping):
        return {}
    ok = [(k, int(v)) for k, v in counters.items() if isinstance(k, str) and _is_int(v)]
    return dict(ok[:PLUGIN_COUNTERS_MAX])


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _checked_estimate(est: LeaderEstimate) -> LeaderEstimate:
    """An estimator's output as the core can use it; a malformed or non-finite state or
    trajectory raises, as the plugin's error."""
    if not isinstance(est, LeaderEstimate):
        raise TypeError(f"tick returned a {type(est).__name__}, not a LeaderEstimate")
    for name, value, ok in (
        ("state", est.state, lambda a: a.shape == (5,)),
        ("traj", est.traj, lambda a: a.ndim == 2 and a.shape[0] >= 1 and a.shape[1] == 5),
    ):
        if value is not None and not (
            isinstance(value, np.ndarray) and ok(value) and np.isfinite(value).all()
        ):
            raise ValueError(f"LeaderEstimate.{name}: not a finite array of the right shape")
    return est


def _commands(out: ControlOutput, horizon: int) -> np.ndarray:
    """(N, 2) commands from a controller's output: its plan, or its command held (the
    default prediction). A malformed output raises, as the plugin's error."""
    v, w = out.command
    v, w = float(v), float(w)
    if out.plan is None:
        return np.tile([v, w], (horizon, 1))
    plan = np.asarray(out.plan, dtype=float)
    if plan.shape != (horizon, 2):
        raise ValueError(f"plan: shape {plan.shape}, expected ({horizon}, 2)")
    first = plan[0].tolist()
    if first != [v, w] and all(math.isfinite(c) for c in first):
        raise ValueError(f"plan: row 0 {first} is not the command {[v, w]}")
    return plan
