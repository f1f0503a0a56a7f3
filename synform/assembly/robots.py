"""Scenario -> one robot's core objects: controller and delay parameters, agent spec, clock,
initial pose.
"""

from __future__ import annotations

import functools
import math

from synform.agents.alg1_unified_control import AgentSpec, make_controller, make_estimator
from synform.agents.clock import ClockEvent, SkewedClock
from synform.agents.control.io_linearization import IoLinearizationParams
from synform.agents.control.mpc import MpcParams
from synform.agents.delay import DelayParams
from synform.agents.pose_filter import PoseFilter, PoseFilterParams
from synform.assembly.solver_cache import mpc_solver
from synform.scenario import plugins
from synform.scenario.fields import ScenarioError
from synform.scenario.schema import Scenario


def mpc_params(scn: Scenario) -> MpcParams:
    c = scn.controller
    root = next(r.reference for r in scn.robots.values() if r.leader is None)
    assert root is not None, "the schema gives the root a reference"
    return MpcParams(
        horizon=c.horizon,
        period_s=scn.period_s,
        d_m=c.d_m,
        q=c.q,
        r=c.r,
        q_terminal=c.q_terminal,
        terminal=c.terminal,
        terminal_twist=(root.v_mps, root.w_radps),
        v_max_mps=c.v_max_mps,
        w_max_radps=c.w_max_radps,
        a_v_max_mps2=c.a_v_max_mps2,
        a_w_max_radps2=c.a_w_max_radps2,
        solver=c.solver,
        max_iter=c.max_iter,
        iter_budget=c.iter_budget,
        reference=c.reference,
        q_velocity=c.q_velocity,
        avoid_slots=c.avoid_slots,
        safety_margin_m=c.safety_margin_m,
        avoid_weight=c.avoid_weight,
        avoid_horizon_s=c.avoid_horizon_s,
    )


def delay_params(scn: Scenario) -> DelayParams:
    c = scn.controller
    return DelayParams(
        dmin_steps=scn.dmin_steps,
        dmax_steps=scn.dmax_steps,
        period_s=scn.period_s,
        max_ahead_steps=max(c.horizon + c.extrapolation_steps, scn.dmax_steps),
        max_drift_ppm=scn.sync.max_drift_ppm,
        stop_steps=c.stop_s / scn.period_s if c.stop == "glide" else None,
    )


def agent_spec(scn: Scenario, rid: str) -> AgentSpec:
    r = scn.robots[rid]
    ref = (r.reference.v_mps, r.reference.w_radps) if r.reference else (0.0, 0.0)
    return AgentSpec(
        robot_id=rid,
        leader_id=r.leader,
        rho_m=r.rho_m or 0.0,
        phi_rad=r.phi_rad,
        reference=ref,
        controller=r.controller,
        delay_mode=r.delay_mode,
        mpc=mpc_params(scn),
        io=IoLinearizationParams(k1=scn.controller.k1, k2=scn.controller.k2),
        delay=delay_params(scn),
        slot_blend_mps=scn.controller.slot_blend_mps,
        radius_m=r.radius_m,
        mpc_compiled=mpc_solver(mpc_params(scn), scn.controller.codegen)
        if r.controller == "mpc"
        else None,
        controller_factory=_bound(scn, f"robots.{rid}.controller", r.controller_params),
        estimator_factory=_bound(scn, f"robots.{rid}.delay_mode", r.delay_params),
    )


def _bound(scn: Scenario, field: str, params: dict) -> functools.partial | None:
    """The plugin named at ``field`` with its params bound (None: a built-in)."""
    plugin = scn.plugins.get(field)
    return None if plugin is None else functools.partial(plugin.factory, **params)


def check_agent_plugins(scn: Scenario) -> None:
    """Build every robot's controller and estimator plugins once (``check_plugins``)."""
    for rid in scn.robots:
        spec = None
        for key, kind, make in (
            ("controller", plugins.CONTROLLERS, make_controller),
            ("delay_mode", plugins.ESTIMATORS, make_estimator),
        ):
            plugin = scn.plugins.get(f"robots.{rid}.{key}")
            if plugin is None:
                continue
            spec = spec or agent_spec(scn, rid)
            params = "controller_params" if key == "controller" else "delay_params"
            try:
                built = make(spec)
            except Exception as exc:  # whatever a user's constructor raises
                raise ScenarioError(
                    f"robots.{rid}.{params}: {plugin.name} rejected them ({plugins.why(exc)})"
                ) from None
            check_built(built, plugin, kind)


def check_built(built: object, plugin: plugins.Plugin, kind: plugins.Kind) -> None:
    """What ``plugin``'s factory built satisfies ``kind``'s protocol, or a ScenarioError."""
    try:
        plugins.check_instance(built, plugin, kind)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def prebuild_solver(scn: Scenario) -> str | None:
    """Fill the cache with ``scn``'s MPC solver (compiling it if it is not there yet), so
    the processes that start next only load it; how it runs, or None without an MPC."""
    if not any(r.controller == "mpc" for r in scn.robots.values()):
        return None
    compiled = mpc_solver(mpc_params(scn), scn.controller.codegen)
    return compiled[1] if compiled else f"{scn.controller.solver} interpreted"


def robot_clock(scn: Scenario, rid: str) -> SkewedClock:
    c = scn.robots[rid].clock
    events = tuple(ClockEvent(e.at_s, e.step_s, e.drift_ppm) for e in c.events)
    return SkewedClock(c.offset_s, c.drift_ppm, events)


def initial_pose(scn: Scenario, rid: str) -> tuple[float, float, float]:
    p = scn.robots[rid].pose
    return (p.x_m, p.y_m, math.radians(p.theta_deg))


def pose_filter(scn: Scenario) -> PoseFilter | None:
    """A new pose filter for one robot's agent (``controller.pose_filter``), or None."""
    c = scn.controller
    if c.pose_filter == "none":
        return None
    params = PoseFilterParams(
        sigma_xy_m=c.pose_filter_sigma_xy_m,
        sigma_theta_rad=c.pose_filter_sigma_theta_rad,
        q_xy_mps=c.pose_filter_q_xy_mps,
        q_theta_radps=c.pose_filter_q_theta_radps,
    )
    return PoseFilter(params, scn.period_s)
