"""The world model: every robot's true pose under its zero-order-hold command (pure).

Both shells own one: the sim shell advances it in virtual time, the world process in
monotonic time. Commands take effect at the true time they are applied.

A robot with world models (``RobotWorld``, not ideal) moves by its model instead of the
exact arc: a command reaches its motors ``motors.delay_s`` later, perturbed by slip, and
its model (``WorldModel.step``) integrates the lag and the disturbances; the pose it
receives is :meth:`World.measure`'s (``pose_noise``). An ideal robot takes the exact path
it always took, so scenarios without models keep their numbers. A model that raises (a
user's, ``world.model = "pkg.mod:Class"``) stops its robot where it was, for the rest of
the run; :meth:`World.model_failures` tells the shells, which count and log it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from synform.sim_world.pose_noise import PoseNoise
from synform.sim_world.slip import slipped
from synform.sim_world.streams import NOISE, SLIP, rng_from_state, rng_state, robot_rng
from synform.sim_world.unicycle import step_pose
from synform.sim_world.world_models import Guarded, Motion, RobotWorld, WorldModel

Pose = tuple[float, float, float]


@dataclass
class _Body:
    t_s: float
    pose: Pose
    command: tuple[float, float] = (0.0, 0.0)  # the last command given (after saturation)
    # With world models only: the actuated velocity at t_s, what the motors are asked
    # (delayed, slipped), and commands on their way to the motors: (true time, target).
    vel: tuple[float, float] = (0.0, 0.0)
    target: tuple[float, float] = (0.0, 0.0)
    pending: list[tuple[float, tuple[float, float]]] = field(default_factory=list)


@dataclass
class _Models:
    params: RobotWorld
    model: WorldModel
    noise: PoseNoise | None
    slip_rng: np.random.Generator | None


def braked(command: tuple[float, float], dv: float, dw: float) -> tuple[float, float]:
    """``command`` one braking step closer to rest: each component's magnitude down by at
    most ``dv`` / ``dw`` (the actuator watchdog's step within the acceleration bounds)."""
    v, w = command
    return math.copysign(max(abs(v) - dv, 0.0), v), math.copysign(max(abs(w) - dw, 0.0), w)


class World:
    def __init__(
        self,
        poses: dict[str, Pose],
        t0_s: float = 0.0,
        worlds: Mapping[str, RobotWorld | None] | None = None,
        seed: int = 0,
    ) -> None:
        self._bodies = {rid: _Body(t0_s, pose) for rid, pose in poses.items()}
        self._models: dict[str, _Models] = {}
        for rid, params in (worlds or {}).items():
            if params is None or params.ideal:
                continue
            noise = params.pose_noise
            self._models[rid] = _Models(
                params,
                params.build(),
                None if noise is None else PoseNoise(noise, robot_rng(seed, rid, NOISE)),
                None if params.slip is None else robot_rng(seed, rid, SLIP),
            )

    @property
    def robots(self) -> list[str]:
        return list(self._bodies)

    def _motion(self, rid: str, t_s: float) -> tuple[Motion, tuple[float, float], int]:
        """A modelled robot's state at ``t_s``, the motors' target then and how many of its
        pending commands have reached them (nothing changes, unless the model fails)."""
        b, m = self._bodies[rid], self._models[rid]
        s: Motion = (*b.pose, *b.vel)
        t, target, done = b.t_s, b.target, 0
        for t_eff, nxt in b.pending:
            if t_eff > t_s:
                break
            s, t, target, done = m.model.step(s, target, t, t_eff - t), t_eff, nxt, done + 1
        return m.model.step(s, target, t, t_s - t), target, done

    def pose_at(self, rid: str, t_s: float) -> Pose:
        """True pose at ``t_s`` (not before the last command change)."""
        b = self._bodies[rid]
        dt = t_s - b.t_s
        assert dt >= -1e-9, "the world cannot be read in its past"
        if rid in self._models:
            return self._motion(rid, max(t_s, b.t_s))[0][:3]
        return step_pose(*b.pose, *b.command, max(dt, 0.0))

    def velocity_at(self, rid: str, t_s: float) -> tuple[float, float]:
        """The velocity the robot's actuators apply at ``t_s`` (its odometry): the command
        held, or under motor lag and delay what the motors have reached."""
        if rid not in self._models:
            return self._bodies[rid].command
        return self._motion(rid, max(t_s, self._bodies[rid].t_s))[0][3:]

    def measure(self, rid: str, t_s: float) -> Pose:
        """The pose robot ``rid`` receives for true time ``t_s``: the true one, or with
        ``pose_noise`` its measurement (the same for the same instant)."""
        pose = self.pose_at(rid, t_s)
        m = self._models.get(rid)
        return pose if m is None or m.noise is None else m.noise.measure(t_s, pose)

    def last_measured(self, rid: str, since_s: float = -math.inf) -> Pose | None:
        """The last pose :meth:`measure` gave robot ``rid`` with pose noise, if it was for a
        true time from ``since_s`` on (None without noise, or if older)."""
        m = self._models.get(rid)
        last = None if m is None or m.noise is None else m.noise.last
        return None if last is None or last[0] < since_s else last[1]

    def model_failures(self) -> dict[str, str]:
        """Robot -> the traceback of its world model's run-time failure (it is stopped)."""
        return {
            rid: m.model.failure
            for rid, m in self._models.items()
            if isinstance(m.model, Guarded) and m.model.failure is not None
        }

    def command(self, rid: str) -> tuple[float, float]:
        return self._bodies[rid].command

    def apply(self, rid: str, t_s: float, command: tuple[float, float]) -> None:
        """From ``t_s`` on, robot ``rid`` moves with ``command`` (its motors, if modelled,
        are asked for it from ``t_s + motors.delay_s`` on)."""
        assert all(math.isfinite(c) for c in command), "commands are validated before the world"
        b = self._bodies[rid]
        m = self._models.get(rid)
        if m is None:
            b.pose = self.pose_at(rid, t_s)
        else:
            t_s = max(t_s, b.t_s)
            s, b.target, done = self._motion(rid, t_s)
            b.pose, b.vel, b.pending = s[:3], s[3:], b.pending[done:]
            target = command if m.slip_rng is None else slipped(m.params.slip, m.slip_rng, command)  # type: ignore[arg-type]
            delay = m.params.motors.delay_s if m.params.motors is not None else 0.0
            if delay > 0.0:
                b.pending.append((t_s + delay, target))
            else:
                b.target = target
        b.t_s = max(t_s, b.t_s)
        b.command = command

    def state(self) -> dict[str, list]:
        """Per robot ``[t_s, x, y, θ, v, ω]``: the last command change and the command held
        since (a checkpoint's, ``sim_world.checkpoint``); a modelled robot's also has the
        actuated velocity, the motors' target, the pending commands and its streams."""
        out: dict[str, list] = {}
        for rid, b in self._bodies.items():
            row: list[Any] = [b.t_s, *b.pose, *b.command]
            m = self._models.get(rid)
            if m is not None:
                streams = {
                    "noise": None if m.noise is None else m.noise.state(),
                    "slip": None if m.slip_rng is None else rng_state(m.slip_rng),
                }
                pending = [[t, *c] for t, c in b.pending]
                row += [*b.vel, *b.target, pending, streams]
            out[rid] = row
        return out

    @classmethod
    def from_state(
        cls, state: dict[str, list], worlds: Mapping[str, RobotWorld | None] | None = None
    ) -> World:
        w = cls({}, worlds=None)
        for rid, (t_s, x, y, th, v, om, *rest) in state.items():
            pose, command = (float(x), float(y), float(th)), (float(v), float(om))
            b = _Body(float(t_s), pose, command)
            w._bodies[rid] = b
            params = (worlds or {}).get(rid)
            if params is None or params.ideal:
                if rest:
                    raise ValueError(f"world.{rid}: models' state for a robot without models")
                continue
            vv, vw, tv, tw, pending, streams = rest
            b.vel, b.target = (float(vv), float(vw)), (float(tv), float(tw))
            b.pending = [(float(t), (float(cv), float(cw))) for t, cv, cw in pending]
            noise = streams["noise"]
            w._models[rid] = _Models(
                params,
                params.build(),
                None if noise is None else PoseNoise.from_state(params.pose_noise, noise),  # type: ignore[arg-type]
                None if streams["slip"] is None else rng_from_state(streams["slip"]),
            )
        return w
