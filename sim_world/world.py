"""The world model: every robot's true pose under its zero-order-hold command (pure).

Both shells own one: the sim shell advances it in virtual time, the world process in
monotonic time. Commands take effect at the true time they are applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synform.sim_world.unicycle import step_pose


@dataclass
class _Body:
    t_s: float
    pose: tuple[float, float, float]
    command: tuple[float, float] = (0.0, 0.0)


def braked(command: tuple[float, float], dv: float, dw: float) -> tuple[float, float]:
    """``command`` one braking step closer to rest: each component's magnitude down by at
    most ``dv`` / ``dw`` (the actuator watchdog's step within the acceleration bounds)."""
    v, w = command
    return math.copysign(max(abs(v) - dv, 0.0), v), math.copysign(max(abs(w) - dw, 0.0), w)


class World:
    def __init__(self, poses: dict[str, tuple[float, float, float]], t0_s: float = 0.0) -> None:
        self._bodies = {rid: _Body(t0_s, pose) for rid, pose in poses.items()}

    @property
    def robots(self) -> list[str]:
        return list(self._bodies)

    def pose_at(self, rid: str, t_s: float) -> tuple[float, float, float]:
        """True pose at ``t_s`` (not before the last command change)."""
        b = self._bodies[rid]
        dt = t_s - b.t_s
        assert dt >= -1e-9, "the world cannot be read in its past"
        return step_pose(*b.pose, *b.command, max(dt, 0.0))

    def command(self, rid: str) -> tuple[float, float]:
        return self._bodies[rid].command

    def apply(self, rid: str, t_s: float, command: tuple[float, float]) -> None:
        """From ``t_s`` on, robot ``rid`` moves with ``command``."""
        assert all(math.isfinite(c) for c in command), "commands are validated before the world"
        b = self._bodies[rid]
        b.pose = self.pose_at(rid, t_s)
        b.t_s = max(t_s, b.t_s)
        b.command = command

    def state(self) -> dict[str, list[float]]:
        """Per robot ``[t_s, x, y, θ, v, ω]``: the last command change and the command held
        since (a checkpoint's, ``sim_world.checkpoint``)."""
        return {rid: [b.t_s, *b.pose, *b.command] for rid, b in self._bodies.items()}

    @classmethod
    def from_state(cls, state: dict[str, list[float]]) -> World:
        w = cls({})
        for rid, (t_s, x, y, th, v, om) in state.items():
            pose, command = (float(x), float(y), float(th)), (float(v), float(om))
            w._bodies[rid] = _Body(float(t_s), pose, command)
        return w
