"""The formation's geometry, eq. 5: where a follower's slot is, given its leader's pose, and
the formation error the world measures against it.
"""

from __future__ import annotations

import math


def desired_pose(
    x_j: float, y_j: float, th_j: float, rho_d: float, phi_d: float
) -> tuple[float, float, float]:
    """Eq. 5: where the follower should be, given its leader's pose."""
    return (
        x_j - rho_d * math.cos(phi_d + th_j),
        y_j - rho_d * math.sin(phi_d + th_j),
        th_j,
    )


def formation_error_m(
    follower_xy: tuple[float, float],
    leader_pose: tuple[float, float, float],
    rho_d: float,
    phi_d: float,
) -> float:
    """Distance from the follower's position to its eq. 5 slot (docs/metrics.md)."""
    xd, yd, _ = desired_pose(*leader_pose, rho_d, phi_d)
    return math.hypot(follower_xy[0] - xd, follower_xy[1] - yd)
