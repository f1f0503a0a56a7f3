"""Wheel slip and uneven ground (pure, seeded): the velocity a command produces, perturbed.

When a command takes effect its v and ω are multiplied by ``1 + σ_v·w_v`` and
``1 + σ_ω·w_ω`` (``w ~ N(0, 1)``, from the robot's slip stream), held until the next one:
the ground does not give back exactly what the wheels ask for. Two draws per command,
whatever σ, so the stream's position is the command count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SlipParams:
    sigma_v_frac: float = 0.0
    sigma_w_frac: float = 0.0


def slipped(
    params: SlipParams, rng: np.random.Generator, command: tuple[float, float]
) -> tuple[float, float]:
    wv, ww = rng.standard_normal(2).tolist()
    v, w = command
    return v * (1.0 + params.sigma_v_frac * wv), w * (1.0 + params.sigma_w_frac * ww)
