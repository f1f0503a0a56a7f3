"""A differential-drive robot whose wheels are not the size its controller assumes, as a
synform world model plugin.

The controller commands (v, ω) for wheels of the nominal radius r; the wheels turn at
ω_R = (v + ω·b/2)/r and ω_L = (v − ω·b/2)/r (b: the track), but their radii are
r·(1 + e_R) and r·(1 + e_L), so the robot really moves with

    v' = v·(1 + ē) + ω·b·Δ/4,   ω' = ω·(1 + ē) + v·Δ/b,   ē = (e_R + e_L)/2, Δ = e_R − e_L.

The built-in unicycle (eq. 3, with the scenario's motor lag and disturbances) integrates
(v', ω'); the world applies delay, saturation and slip before, and pose noise after.
"""

from __future__ import annotations

from synform.api import Motion, MotorParams, RobotWorld, Unicycle


class WheelRadiusError:
    def __init__(
        self,
        world: RobotWorld,
        right_error: float = 0.0,
        left_error: float = 0.0,
        track_m: float = 0.3,
    ) -> None:
        if track_m <= 0.0:
            raise ValueError(f"track_m {track_m} must be > 0")
        self.mean = (right_error + left_error) / 2  # ē
        self.diff = right_error - left_error  # Δ
        self.track = track_m
        self.unicycle = Unicycle(world.motors or MotorParams(), world.disturbances)

    def step(self, state: Motion, command: tuple[float, float], t_s: float, dt_s: float) -> Motion:
        v, w = command
        true_v = v * (1 + self.mean) + w * self.track * self.diff / 4
        true_w = w * (1 + self.mean) + v * self.diff / self.track
        return self.unicycle.step(state, (true_v, true_w), t_s, dt_s)
