"""Motors with a time constant (pure): a first-order lag on v and ω and a pure delay.

A command ``c`` reaches the motors ``delay_s`` after the world is given it; from then
each actuated velocity follows ``u' = (c − u)/τ``, exactly: ``u(t) = c + (u₀ − c)·e^{−t/τ}``
(τ = 0: ``u = c`` at once). The saturation of ``actuator = "saturate"`` acts on the command
before, as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MotorParams:
    tau_v_s: float = 0.0  # lag of the forward speed
    tau_w_s: float = 0.0  # lag of the turn rate
    delay_s: float = 0.0  # pure delay from the command to the motors


def lag(u0: float, c: float, tau_s: float, h_s: float) -> tuple[float, float]:
    """(mean of ``u`` over the next ``h_s``, ``u`` at its end), from ``u0`` towards ``c``."""
    if tau_s <= 0.0 or h_s <= 0.0:
        return (c, c) if tau_s <= 0.0 else (u0, u0)
    decay = math.exp(-h_s / tau_s)
    return c + (u0 - c) * tau_s / h_s * (1.0 - decay), c + (u0 - c) * decay
