"""Leader-follower geometry: tracking error (eq. 10), its dynamics (eq. 11), and the slot
reference -- the slot's own path as the desired pose (derivation in docs/control.md).

``d`` is the handling-point distance of eq. 6 (0.2 m in the paper). Angles in radians,
lengths in metres, velocities in m/s and rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from synform.sim_world.formation import desired_pose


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


def frame_error_rates(
    e_x: Any,
    e_y: Any,
    e_th: Any,
    v_i: Any,
    w_i: Any,
    v_r: Any,
    u_r: Any,
    w_r: Any,
    d: Any,
    sin: Callable[[Any], Any] = math.sin,
    cos: Callable[[Any], Any] = math.cos,
) -> tuple[Any, Any, Any]:
    """Eq. 10's error against any moving reference pose, differentiated.

    The reference moves with body velocity ``(v_r, u_r)`` (forward, left) and turn rate
    ``w_r``. Eq. 11 is the case ``v_r = v_j + ρ·ω_j·sin φ``, ``u_r = -ρ·ω_j·cos φ``,
    ``w_r = ω_j``; ``e = 0`` is an equilibrium exactly when ``u_r = 0``.
    """
    side = u_r + d * w_r
    de_x = v_r * cos(e_th) - side * sin(e_th) + e_y * w_i - v_i
    de_y = v_r * sin(e_th) + side * cos(e_th) - e_x * w_i - d * w_i
    de_th = w_r - w_i
    return de_x, de_y, de_th


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def slot_velocity(
    v_j: Any,
    w_j: Any,
    rho_d: Any,
    phi_d: Any,
    sin: Callable[[Any], Any] = math.sin,
    cos: Callable[[Any], Any] = math.cos,
) -> tuple[Any, Any]:
    """``(a, b)``: the eq. 5 slot's velocity in its leader's frame while the leader moves at
    ``(v_j, ω_j)`` (pass ``casadi.sin/cos`` for symbols)."""
    return v_j + rho_d * w_j * sin(phi_d), -rho_d * w_j * cos(phi_d)


def slot_frame(
    v_j: float, w_j: float, rho_d: float, phi_d: float, blend_mps: float
) -> tuple[float, float, float]:
    """``(α, v_s, u_s)``: the slot's heading relative to its leader's, and its body velocity.

    In the leader's frame the eq. 5 slot moves at ``(a, b) = (v_j + ρ·ω_j·sin φ,
    -ρ·ω_j·cos φ)``. Its heading is the tangent ``α = atan(b / a)``, on the branch within
    90° of the leader's (a slot beyond the centre of the turn, ``a < 0``, reverses), so
    ``v_s = ±|(a, b)|`` and ``u_s = 0``. Where the forward speed ``|a|`` is below
    ``blend_mps`` the tangent is undefined or flips: α blends smoothly to 0 (the leader's
    heading) and ``u_s`` carries the sideways motion a unicycle cannot follow.
    """
    a, b = slot_velocity(v_j, w_j, rho_d, phi_d)
    s = _smoothstep(abs(a) / blend_mps)
    alpha = s * math.atan(b / a) if s > 0.0 else 0.0
    c, sn = math.cos(alpha), math.sin(alpha)
    return alpha, a * c + b * sn, b * c - a * sn


def slot_pose(
    leader: tuple[float, ...], rho_d: float, phi_d: float, blend_mps: float
) -> tuple[float, float, float]:
    """Eq. 5's position with the slot's own heading, from the leader's ``(x, y, θ, v, ω)``."""
    x_j, y_j, th_j, v_j, w_j = leader
    alpha = slot_frame(v_j, w_j, rho_d, phi_d, blend_mps)[0]
    x_d, y_d, _ = desired_pose(x_j, y_j, th_j, rho_d, phi_d)
    return x_d, y_d, th_j + alpha


def slot_twists(
    rows: np.ndarray, rho_d: float, phi_d: float, period_s: float, blend_mps: float
) -> np.ndarray:
    """``(v_s, u_s, ω_s)`` of the slot over each period between consecutive leader rows.

    Within a period the leader's command is constant, so the slot turns with ``ω_j`` at a
    constant body velocity; where the command changes α steps, and the step is spread over
    the period so that the reference heading stays continuous.
    """
    leader = rows.tolist()
    frames = [slot_frame(r[3], r[4], rho_d, phi_d, blend_mps) for r in leader]
    out = []
    for k in range(len(frames) - 1):
        alpha, v_s, u_s = frames[k]
        d_alpha = frames[k + 1][0] - alpha  # both within ±90°: no wrapping
        out.append((v_s, u_s, leader[k][4] + d_alpha / period_s))
    return np.array(out, dtype=float).reshape(-1, 3)
