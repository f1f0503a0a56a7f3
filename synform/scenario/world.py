"""The ``[world]`` table and ``robots.<id>.world``: each robot's world models (pose noise,
motors, slip, disturbances, the motion model). A robot's own table overrides the top-level
one key by key (``pose_noise``, ``motors``, ``slip``, ``disturbances``, ``model``); absent
everywhere, the robot is ideal (eq. 3, exact poses) as without the table.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, ValidationInfo, field_validator

from synform.scenario.fields import Finite, NonNeg, Positive, _Strict

MODELS = ("unicycle",)  # built in; or a user's "pkg.mod:Class" / entry point (plugins.py)


class PoseNoiseCfg(_Strict):
    sigma_xy_m: NonNeg = 0.0
    sigma_theta_rad: NonNeg = 0.0
    bias_x_m: Finite = 0.0
    bias_y_m: Finite = 0.0
    outlier_p: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    outlier_m: NonNeg = 0.0
    tau_s: NonNeg = 0.0  # Gauss–Markov correlation time; 0: white


class MotorsCfg(_Strict):
    tau_v_s: NonNeg = 0.0
    tau_w_s: NonNeg = 0.0
    delay_s: NonNeg = 0.0


class SlipCfg(_Strict):
    sigma_v_frac: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    sigma_w_frac: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class DiscCfg(_Strict):
    x_m: Finite
    y_m: Finite
    radius_m: Positive


class DisturbanceCfg(_Strict):
    vx_mps: Annotated[float, Field(ge=-100.0, le=100.0)] = 0.0
    vy_mps: Annotated[float, Field(ge=-100.0, le=100.0)] = 0.0
    from_s: NonNeg = 0.0
    to_s: Positive | None = None  # None: to the end of the run
    disc: DiscCfg | None = None  # None: everywhere

    @field_validator("to_s")
    @classmethod
    def _after_from(cls, v: float | None, info: ValidationInfo) -> float | None:
        if v is not None and v <= info.data.get("from_s", 0.0):
            raise ValueError("to_s must be after from_s")
        return v


class WorldCfg(_Strict):
    model: str | None = None  # None: "unicycle"; or a plugin (docs/plugins.md)
    model_params: dict[str, Any] | None = None  # to a plugin model's constructor
    pose_noise: PoseNoiseCfg | None = None
    motors: MotorsCfg | None = None
    slip: SlipCfg | None = None
    disturbances: tuple[DisturbanceCfg, ...] | None = None

    def over(self, base: WorldCfg | None) -> WorldCfg:
        """This table over ``base``: each key set here replaces ``base``'s (a ``model`` set
        here comes with its own ``model_params``: none if not set here)."""
        if base is None:
            return self
        update = {k: getattr(self, k) for k in self.model_fields_set}
        if "model" in update:
            update.setdefault("model_params", self.model_params)
        return base.model_copy(update=update)


def world_problem(
    top: WorldCfg | None, robots: dict[str, WorldCfg | None], horizon_s: float
) -> str | None:
    """A one-line error, or None: a motor delay the controller's horizon cannot see past."""
    for rid, own in robots.items():
        cfg = own.over(top) if own is not None else top
        if cfg is None or cfg.motors is None:
            continue
        if cfg.motors.delay_s > horizon_s:
            where = f"robots.{rid}.world" if own is not None and own.motors else "world"
            return (
                f"{where}.motors.delay_s: {cfg.motors.delay_s} s is longer than the "
                f"controller's horizon ({horizon_s:g} s)"
            )
    return None
