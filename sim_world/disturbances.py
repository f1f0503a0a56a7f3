"""Disturbances (pure): a drift velocity added to a robot's motion (current, wind, a
sloped floor), over a time window and optionally only inside a disc."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Disturbance:
    vx_mps: float
    vy_mps: float
    from_s: float = 0.0
    to_s: float = float("inf")
    disc: tuple[float, float, float] | None = None  # (x_m, y_m, radius_m); None: everywhere

    def drift(self, t_s: float, x: float, y: float) -> tuple[float, float]:
        """Its velocity at true time ``t_s`` on a robot at (x, y): in [from_s, to_s), inside."""
        if not self.from_s <= t_s < self.to_s:
            return 0.0, 0.0
        if self.disc is not None:
            cx, cy, r = self.disc
            if (x - cx) ** 2 + (y - cy) ** 2 > r * r:
                return 0.0, 0.0
        return self.vx_mps, self.vy_mps


def drift(ds: Sequence[Disturbance], t_s: float, x: float, y: float) -> tuple[float, float]:
    vx = vy = 0.0
    for d in ds:
        dx, dy = d.drift(t_s, x, y)
        vx, vy = vx + dx, vy + dy
    return vx, vy


def edges(ds: Sequence[Disturbance]) -> list[float]:
    """The times at which some disturbance starts or stops (integration breaks there)."""
    return sorted({t for d in ds for t in (d.from_s, d.to_s) if t != float("inf")})
