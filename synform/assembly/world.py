"""Scenario -> what the world and the metrics know of a run (:class:`RunSpec`)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from synform.assembly.robots import initial_pose
from synform.scenario.fault_commands import fault_window_events
from synform.scenario.schema import Scenario
from synform.sim_world.disturbances import Disturbance
from synform.sim_world.footprints import Obstacle
from synform.sim_world.motors import MotorParams
from synform.sim_world.pose_noise import PoseNoiseParams
from synform.sim_world.run_spec import RobotSpec, RunSpec
from synform.sim_world.slip import SlipParams
from synform.sim_world.world_models import RobotWorld


def _params(kind: type, cfg: BaseModel | None) -> Any:
    return None if cfg is None else kind(**cfg.model_dump())


def robot_world(scn: Scenario, rid: str) -> RobotWorld | None:
    """Robot ``rid``'s world models as the core's parameters (None: ideal)."""
    cfg = scn.robot_world(rid)
    if cfg is None:
        return None
    world = RobotWorld(
        model=cfg.model or "unicycle",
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
