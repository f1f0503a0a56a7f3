"""Leader-follower geometry: desired pose (eq. 5), tracking error (eq. 10), its dynamics (eq. 11).

``d`` is the handling-point distance of eq. 6 (0.2 m in the paper). Angles in radians,
lengths in metres, velocities in m/s and rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


def tracking_error(
    follower: tuple[float, float, float],
    leader: tuple[float, float, float],
    rho_d: float,
    phi_d: float,
    d: float,
) -> tuple[float, float, float]:
    """Eq. 10: ``(e_x, e_y, e_θ)`` in the follower's frame at the handling point."""
    x_i, y_i, th_i = follower
    x_j, y_j, th_j = leader
    c, s = math.cos(th_i), math.sin(th_i)
    dth = th_j - th_i
    e_x = (x_j - x_i) * c + (y_j - y_i) * s - rho_d * math.cos(phi_d + dth) + d * math.cos(dth) - d
    e_y = (y_j - y_i) * c - (x_j - x_i) * s - rho_d * math.sin(phi_d + dth) + d * math.sin(dth)
    e_th = math.atan2(math.sin(dth), math.cos(dth))  # wrapped: the error is an angle
    return e_x, e_y, e_th


def error_rates(
    e_x: Any,
    e_y: Any,
    e_th: Any,
    v_i: Any,
    w_i: Any,
    v_j: Any,
    w_j: Any,
    rho_d: Any,
    phi_d: Any,
    d: Any,
    sin: Callable[[Any], Any] = math.sin,
    cos: Callable[[Any], Any] = math.cos,
) -> tuple[Any, Any, Any]:
    """Eq. 11 (Fig. 5 model). Pass ``casadi.sin/cos`` to build the MPC's symbolic model."""
    de_x = v_j * cos(e_th) + e_y * w_i - v_i + rho_d * w_j * sin(phi_d + e_th) - d * w_j * sin(e_th)
    de_y = (
        v_j * sin(e_th)
        - e_x * w_i
        - d * w_i
        - rho_d * w_j * cos(phi_d + e_th)
        + d * w_j * cos(e_th)
    )
    de_th = w_j - w_i
    return de_x, de_y, de_th
