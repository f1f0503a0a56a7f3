"""Scenario -> what the world and the metrics know of a run (:class:`RunSpec`)."""

from __future__ import annotations

import functools
from typing import Any

from pydantic import BaseModel

from synform.assembly.robots import check_agent_plugins, check_built, initial_pose
from synform.scenario import plugins
from synform.scenario.fault_commands import fault_window_events
from synform.scenario.fields import ScenarioError
from synform.scenario.schema import Scenario
from synform.sim_world.disturbances import Disturbance
from synform.sim_world.footprints import Obstacle
from synform.sim_world.motors import MotorParams
from synform.sim_world.pose_noise import PoseNoiseParams
from synform.sim_world.run_spec import RobotSpec, RunSpec
from synform.sim_world.slip import SlipParams
from synform.sim_world.world import World
from synform.sim_world.world_models import RobotWorld


def _params(kind: type, cfg: BaseModel | None) -> Any:
    return None if cfg is None else kind(**cfg.model_dump())


def robot_world(scn: Scenario, rid: str) -> RobotWorld | None:
    """Robot ``rid``'s world models as the core's parameters (None: ideal)."""
    cfg = scn.robot_world(rid)
    if cfg is None:
        return None
    field = scn.world_model_field(rid)
    plugin = None if field is None else scn.plugins.get(field)
    world = RobotWorld(
        model=cfg.model or "unicycle",
        factory=None
        if plugin is None
        else functools.partial(plugin.factory, **(cfg.model_params or {})),
        pose_noise=_params(PoseNoiseParams, cfg.pose_noise),
        motors=_params(MotorParams, cfg.motors),
        slip=_params(SlipParams, cfg.slip),
        disturbances=tuple(
            Disturbance(
                d.vx_mps,
                d.vy_mps,
                d.from_s,
                float("inf") if d.to_s is None else d.to_s,
                None if d.disc is None else (d.disc.x_m, d.disc.y_m, d.disc.radius_m),
            )
            for d in cfg.disturbances or ()
        ),
    )
    return None if world.ideal else world


def run_spec(scn: Scenario, duration_s: float | None = None, seed: int | None = None) -> RunSpec:
    """The run of ``scn`` (for ``duration_s``, default the scenario's; its world models'
    streams from ``seed``, default the scenario's)."""
    duration_s = scn.duration_s if duration_s is None else duration_s
    robots = {}
    for rid in scn.order():
        r = scn.robots[rid]
        robots[rid] = RobotSpec(
            pose=initial_pose(scn, rid),
            leader=r.leader,
            rho_m=r.rho_m or 0.0,
            phi_rad=r.phi_rad,
            controller=r.controller,
            delay_mode=r.delay_mode,
            radius_m=r.radius_m,
            sensing_range_m=r.sensing_range_m,
            senses=r.controller != "io_linearization" and scn.controller.avoid_slots > 0,
            limits=(
                (scn.controller.v_max_mps, scn.controller.w_max_radps)
                if r.actuator == "saturate"
                else None
            ),
            world=robot_world(scn, rid),
        )
    return RunSpec(
        name=scn.name,
        period_s=scn.period_s,
        duration_s=duration_s,
        robots=robots,
        settle_threshold_m=scn.settle_threshold_m,
        steady_window_s=scn.steady_window_s,
        a_v_max_mps2=scn.controller.a_v_max_mps2,
        a_w_max_radps2=scn.controller.a_w_max_radps2,
        fault_windows=tuple(fault_window_events(scn.network, duration_s)),
        obstacles=tuple(Obstacle(o.x_m, o.y_m, o.radius_m) for o in scn.obstacles),
        seed=scn.seed if seed is None else seed,
    )


def check_plugins(scn: Scenario) -> None:
    """Build every robot's plugins once, so that params a plugin rejects, or an object
    that does not satisfy its protocol, are a one-line scenario error before a run starts."""
    check_agent_plugins(scn)
    for rid in scn.robots:
        field = scn.world_model_field(rid)
        plugin = None if field is None else scn.plugins.get(field)
        world = robot_world(scn, rid)
        if plugin is None or world is None or world.factory is None:
            continue
        try:
            built = world.factory(world)  # as both shells build it (then guard it)
        except Exception as exc:  # whatever a user's constructor raises
            raise ScenarioError(
                f"{field}_params: {plugin.name} rejected them ({plugins.why(exc)})"
            ) from None
        check_built(built, plugin, plugins.WORLD_MODELS)


def add_world_model_errors(
    scn: Scenario, world: World, counters: dict[str, dict[str, int]]
) -> None:
    """``world_model_errors`` into the counters of each robot whose world model is a plugin
    (1 if it failed and its robot stopped; the key is absent for the built-in model)."""
    failed = world.model_failures()
    for rid in scn.robots:
        field = scn.world_model_field(rid)
        if field is not None and field in scn.plugins:
            counters.setdefault(rid, {})["world_model_errors"] = int(rid in failed)
