"""The per-robot and controller tables of a scenario: pose, leader and slot (eq. 5), clock,
controller (Fig. 5 weights and bounds), delay mode, and the sync mode's clock knowledge.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
)

from synform.scenario.fields import Finite, NonNeg, Positive, _Strict
from synform.scenario.world import WorldCfg


class ClockEventCfg(_Strict):
    at_s: NonNeg  # true time of the event
    step_s: Annotated[float, Field(ge=-1e6, le=1e6)] = 0.0  # wall-clock step
    drift_ppm: Annotated[float, Field(ge=-1e5, le=1e5)] | None = None  # new drift


class ClockCfg(_Strict):
    offset_s: Annotated[float, Field(ge=-1e6, le=1e6)] = 0.0
    drift_ppm: Annotated[float, Field(ge=-1e5, le=1e5)] = 0.0
    events: tuple[ClockEventCfg, ...] = ()


class PoseCfg(_Strict):
    x_m: Finite = 0.0
    y_m: Finite = 0.0
    theta_deg: Finite = 0.0


class ObstacleCfg(_Strict):
    """A static disc obstacle."""

    x_m: Finite
    y_m: Finite
    radius_m: Positive


class ReferenceCfg(_Strict):
    v_mps: Finite  # v_r of Alg. 1
    w_radps: Finite  # ω_r of Alg. 1


class RobotCfg(_Strict):
    pose: PoseCfg = PoseCfg()
    leader: str | None = None  # None: the root, which tracks its virtual leader (Alg. 1)
    rho_m: Positive | None = None  # ρ_d
    phi_deg: Annotated[float, Field(ge=-180.0, le=180.0)] | None = None  # φ_d
    reference: ReferenceCfg | None = None  # root only
    # A built-in ("mpc", "io_linearization"; a delay mode) or a plugin: "module:attr" or an
    # entry point's name (docs/plugins.md); its params go to the plugin's constructor.
    controller: Annotated[str, Field(min_length=1, max_length=200)] = "mpc"
    delay_mode: Annotated[str, Field(min_length=1, max_length=200)] = "syn_point"
    controller_params: dict[str, Any] = Field(default_factory=dict)
    delay_params: dict[str, Any] = Field(default_factory=dict)
    clock: ClockCfg = ClockCfg()
    radius_m: Annotated[float, Field(ge=0.0, le=100.0)] = 0.2  # footprint disc
    sensing_range_m: Annotated[float, Field(ge=0.0, le=1000.0)] = 4.0  # surface to surface
    # "ideal": the world applies any command as sent (the paper); "saturate": its motors
    # clip a command to the controller's v_max_mps / w_max_radps, and the world counts it.
    actuator: Literal["ideal", "saturate"] = "ideal"
    world: WorldCfg | None = None  # over the scenario's [world], key by key

    @property
    def phi_rad(self) -> float:
        return math.radians(self.phi_deg or 0.0)


class ControllerCfg(_Strict):
    horizon: Annotated[int, Field(ge=1, le=100)] = 10  # N
    extrapolation_steps: Annotated[int, Field(ge=0, le=100)] = 0  # beyond the horizon
    d_m: Positive = 0.2
    q: tuple[NonNeg, NonNeg, NonNeg] = (0.8, 0.8, 0.4)
    r: tuple[NonNeg, NonNeg] = (0.2, 0.2)
    q_terminal: tuple[NonNeg, NonNeg, NonNeg] = (1.0, 1.0, 1.0)  # terminal = "identity"
    # "identity": Fig. 5's terminal weight q_terminal on the error; "lqr": the LQR cost-to-go
    # of the error dynamics at the root's reference twist (docs/control.md)
    terminal: Literal["identity", "lqr"] = "identity"
    v_max_mps: Positive = 2.0
    w_max_radps: Positive = 2.0
    a_v_max_mps2: Positive = 5.0
    a_w_max_radps2: Positive = 5.0
    solver: Literal["sqp", "ipopt"] = "sqp"
    max_iter: Annotated[int, Field(ge=1, le=1000)] = 3  # SQP iterations per solver call
    # SQP iterations per instant: an unconverged call continues, max_iter at a time, up to
    # this many (docs/control.md, "Converged or safe")
    iter_budget: Annotated[int, Field(ge=1, le=10000)] = 24
    # docs/control.md: what the error is measured against, and the slot reference's terms.
    reference: Literal["paper", "slot"] = "paper"
    slot_blend_mps: Positive = 0.1  # below this forward speed the slot takes the leader's heading
    q_velocity: tuple[NonNeg, NonNeg] = (0.5, 0.0)  # slot: weights on v - v_s, ω - ω_s
    # Past the extrapolation: "brake" (the paper's safe state) or "glide" (the leader is
    # assumed to stop on its last arc over stop_s; the follower stops in formation).
    stop: Literal["brake", "glide"] = "brake"
    stop_s: Positive = 2.0
    # docs/control.md, "The pose filter": the pose the controller sees, "none" as measured.
    pose_filter: Literal["none", "ekf"] = "none"
    pose_filter_sigma_xy_m: Positive = 0.01  # the measurement noise the filter assumes
    pose_filter_sigma_theta_rad: Positive = 0.01
    pose_filter_q_xy_mps: Positive = 0.003  # how far the motion strays from the commands
    pose_filter_q_theta_radps: Positive = 0.0002
    codegen: bool = True  # sqp: compile the solver once into the shared cache
    avoid_slots: Annotated[int, Field(ge=0, le=16)] = 4  # nearest sensed objects avoided
    safety_margin_m: NonNeg = 0.3  # wanted surface-to-surface distance to them
    avoid_weight: NonNeg = 200.0  # penalty weight of that soft safety distance
    avoid_horizon_s: Positive = 1.0  # the penalty covers the horizon up to this far ahead
    k1: Finite = 1.0  # eq. 31 gains (io_linearization)
    k2: Finite = 1.0


class SyncCfg(_Strict):
    """Declared clock knowledge for the ``envelope`` mode (docs/sync.md)."""

    max_drift_ppm: Annotated[float, Field(ge=0.0, le=1e4)] = 200.0  # |rate_rx/rate_tx − 1|
