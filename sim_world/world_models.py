"""What a robot's world is made of, beyond eq. 3 (pure): its motion model, motors, slip,
disturbances and the noise on the pose it receives; and the one small interface a motion
model implements.

A :class:`WorldModel` steps the true state ``(x, y, θ, v, ω)`` (pose and the velocity the
robot really moves with) under the velocity its motors are asked for, over ``dt_s`` from
true time ``t_s``; a user's model (``world.model = "pkg.mod:Class"``) is built as
``Class(world: RobotWorld, **model_params)``. The built-in :class:`Unicycle` is eq. 3
with :mod:`motors` (lag) and :mod:`disturbances`; the world applies the delay, saturation
and slip to a command before the model sees it, and :mod:`pose_noise` makes the
measurement.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from synform.sim_world.disturbances import Disturbance, drift, edges
from synform.sim_world.motors import MotorParams, lag
from synform.sim_world.pose_noise import PoseNoiseParams
from synform.sim_world.slip import SlipParams
from synform.sim_world.unicycle import step_pose

Motion = tuple[float, float, float, float, float]  # x, y, θ, v, ω (actuated)
WORLD_MODEL_MEMBERS = ("step",)  # what a WorldModel must have (the plugin loader checks it)
MAX_SUBSTEP_S = 0.005  # integration step under a lag or a disturbance


class WorldModel(Protocol):
    """A robot's true motion: ``step`` is pure (same arguments, same result)."""

    def step(self, state: Motion, command: tuple[float, float], t_s: float, dt_s: float) -> Motion:
        """The state ``dt_s`` after true time ``t_s`` while the motors are asked ``command``."""
        ...


@dataclass(frozen=True)
class RobotWorld:
    """One robot's world models (``None`` / empty: that effect is absent)."""

    model: str = "unicycle"
    pose_noise: PoseNoiseParams | None = None
    motors: MotorParams | None = None
    slip: SlipParams | None = None
    disturbances: tuple[Disturbance, ...] = ()
    # A user's model (``model`` names it): called with these parameters, it builds the
    # WorldModel; None: the built-in unicycle.
    factory: Callable[[RobotWorld], WorldModel] | None = field(default=None, compare=False)

    @property
    def ideal(self) -> bool:
        """Nothing but eq. 3: the world takes its exact path (numbers as without models)."""
        return (
            self.factory is None
            and self.pose_noise is None
            and self.motors is None
            and self.slip is None
            and not self.disturbances
        )

    def build(self) -> WorldModel:
        """The motion model: the user's (``factory(self)``, checked at each step by
        :class:`Guarded`), or the built-in unicycle."""
        if self.factory is not None:
            return Guarded(self.factory(self))
        return Unicycle(self.motors or MotorParams(), self.disturbances)


class Guarded:
    """A user's model, checked: if its ``step`` raises or returns anything but five finite
    floats, the robot stops where it was (velocity zero) for good, and ``failure`` keeps
    the traceback (the shells count and log it once)."""

    def __init__(self, model: WorldModel) -> None:
        self.model = model
        self.failure: str | None = None

    def step(self, state: Motion, command: tuple[float, float], t_s: float, dt_s: float) -> Motion:
        if self.failure is None:
            try:
                out = tuple(float(c) for c in self.model.step(state, command, t_s, dt_s))
                if len(out) != 5 or not all(math.isfinite(c) for c in out):
                    raise ValueError(f"step returned {out!r}, not five finite floats")
                return out  # type: ignore[return-value]
            except Exception:  # whatever a user's model raises: its robot stops, the run goes on
                self.failure = traceback.format_exc()
        return (*state[:3], 0.0, 0.0)


class Unicycle:
    """Eq. 3 with first-order motors and drift disturbances (exact arcs without either)."""

    def __init__(self, motors: MotorParams, disturbances: Sequence[Disturbance] = ()) -> None:
        self.motors = motors
        self.disturbances = tuple(disturbances)
        self._edges = edges(self.disturbances)
        self._exact = motors.tau_v_s <= 0.0 and motors.tau_w_s <= 0.0 and not self.disturbances

    def step(self, state: Motion, command: tuple[float, float], t_s: float, dt_s: float) -> Motion:
        if dt_s <= 0.0:
            return state
        if self._exact:
            return (*step_pose(*state[:3], *command, dt_s), *command)
        cuts = [e for e in self._edges if t_s < e < t_s + dt_s]
        t = t_s
        for end in (*cuts, t_s + dt_s):
            state = self._substeps(state, command, t, end - t)
            t = end
        return state

    def _substeps(self, s: Motion, command: tuple[float, float], t_s: float, dt_s: float) -> Motion:
        """Within one disturbance window: steps of at most ``MAX_SUBSTEP_S``, each an arc at
        the lag's exact mean velocity, plus the drift at the step's start."""
        n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / n
        x, y, th, v, w = s
        cv, cw = command
        m = self.motors
        for i in range(n):
            v_mean, v = lag(v, cv, m.tau_v_s, h)
            w_mean, w = lag(w, cw, m.tau_w_s, h)
            dx, dy = drift(self.disturbances, t_s + i * h, x, y)
            x, y, th = step_pose(x, y, th, v_mean, w_mean, h)
            x, y = x + dx * h, y + dy * h
        return x, y, th, v, w
