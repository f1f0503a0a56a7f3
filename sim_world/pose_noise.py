"""Measurement noise on the pose a robot receives (pure, seeded): motion capture or a
localization filter as they are, not as the paper's blackboard has them.

Per axis (x, y, θ) a first-order Gauss–Markov process ``n`` of stationary deviation σ and
time constant τ, sampled at the measurement instants::

    n(t₂) = a·n(t₁) + √(1 − a²)·σ·w,   a = exp(−(t₂ − t₁)/τ),   w ~ N(0, 1)

(τ = 0: a = 0, white noise), plus a constant bias on x and y, and with probability
``outlier_p`` an outlier: the position displaced by ``outlier_m`` in a uniformly drawn
direction, for that one measurement. Every measurement draws the same five numbers from
the robot's stream whatever the parameters, so a stream's position is its measurement
count; asked twice for the same instant, it answers the same pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synform.sim_world.streams import rng_from_state, rng_state

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class PoseNoiseParams:
    sigma_xy_m: float = 0.0  # stationary deviation of x and y
    sigma_theta_rad: float = 0.0
    bias_x_m: float = 0.0
    bias_y_m: float = 0.0
    outlier_p: float = 0.0  # probability of an outlier per measurement
    outlier_m: float = 0.0  # its displacement
    tau_s: float = 0.0  # Gauss–Markov time constant; 0: white


class PoseNoise:
    """One robot's measurement noise: its state and its seeded stream."""

    def __init__(self, params: PoseNoiseParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self._n: tuple[float, float, float] | None = None  # the process at the last instant
        self._last: tuple[float, Pose] | None = None  # (t_s, measured) of the last instant

    def measure(self, t_s: float, pose: Pose) -> Pose:
        """The measured pose of true ``pose`` at true time ``t_s`` (instants ascending)."""
        if self._last is not None and abs(t_s - self._last[0]) < 1e-9:
            return self._last[1]
        p = self.params
        w = self.rng.standard_normal(3).tolist()
        u_hit, u_dir = self.rng.random(2).tolist()
        sig = (p.sigma_xy_m, p.sigma_xy_m, p.sigma_theta_rad)
        if self._n is None or self._last is None or p.tau_s <= 0.0:
            a = 0.0
        else:
            a = math.exp(-max(t_s - self._last[0], 0.0) / p.tau_s)
        prev = self._n or (0.0, 0.0, 0.0)
        b = math.sqrt(1.0 - a * a)
        n = tuple(a * pv + b * s * wv for pv, s, wv in zip(prev, sig, w, strict=True))
        x, y, th = pose
        x, y, th = x + n[0] + p.bias_x_m, y + n[1] + p.bias_y_m, th + n[2]
        if u_hit < p.outlier_p:
            x += p.outlier_m * math.cos(2 * math.pi * u_dir)
            y += p.outlier_m * math.sin(2 * math.pi * u_dir)
        self._n = n  # type: ignore[assignment]
        self._last = (t_s, (x, y, th))
        return self._last[1]

    @property
    def last(self) -> tuple[float, Pose] | None:
        """(true time, measured pose) of the last measurement (None before the first)."""
        return self._last

    def state(self) -> dict[str, Any]:
        return {
            "rng": rng_state(self.rng),
            "n": None if self._n is None else list(self._n),
            "last": None if self._last is None else [self._last[0], *self._last[1]],
        }

    @classmethod
    def from_state(cls, params: PoseNoiseParams, state: dict[str, Any]) -> PoseNoise:
        out = cls(params, rng_from_state(state["rng"]))
        if state["n"] is not None:
            nx, ny, nth = state["n"]
            out._n = (float(nx), float(ny), float(nth))
        if state["last"] is not None:
            t, x, y, th = state["last"]
            out._last = (float(t), (float(x), float(y), float(th)))
        return out
