"""The MPC's terminal cost from its error dynamics: the discrete-time LQR cost-to-go.

Linearised at the reference (``e = 0``, the robot moving at the reference twist ``(v_r,
ω_r)``), one period of the controller's model (moving-frame error rates with ``u_r = 0`` and
the zero-order-hold velocity states, ``mpc._discrete_model``) is ``z⁺ = A·z + B·a`` in
``z = (e_x, e_y, e_θ, v − v_r, ω − ω_r)``. With the stage cost ``zᵀQz + aᵀRa`` of the NLP,
the solution ``P`` of the discrete algebraic Riccati equation (DARE)

    P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA

is the infinite-horizon cost of the LQR from ``z``, and ``zᵀPz`` decreases along its closed
loop by at least the stage cost: the terminal cost of the standard MPC stability conditions
(docs/control.md, "Stability ingredients"). A unicycle at rest is not stabilisable by a
linear law (its linearisation loses ``e_y − d·e_θ``), so the design speed has a floor.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

MIN_DESIGN_SPEED_MPS = 0.2  # |v_r| below this is designed at this speed (see above)
DARE_TOL = 1e-10  # relative change of P at which the Riccati iteration has converged
DARE_MAX_ITER = 100_000


def linearized(step: ca.Function, v_r: float, w_r: float, d_m: float) -> tuple[np.ndarray, ...]:
    """``(A, B)`` of ``step(x, u, (v_r, 0, ω_r, d))`` at ``x = (0, 0, 0, v_r, ω_r)``,
    ``u = 0``: an equilibrium of the moving-frame error model."""
    x, u = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    nxt = step(x, u, ca.DM([v_r, 0.0, w_r, d_m]))
    jac = ca.Function("linearized", [x, u], [ca.jacobian(nxt, x), ca.jacobian(nxt, u)])
    a, b = jac(ca.DM([0.0, 0.0, 0.0, v_r, w_r]), ca.DM.zeros(2))
    return np.array(a), np.array(b)


def dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The stabilising solution of the DARE, by the Riccati iteration from ``P = Q`` (it
    converges for a stabilisable ``(A, B)`` and detectable ``(A, Q^½)``, R > 0)."""
    p = q.copy()
    for _ in range(DARE_MAX_ITER):
        bp = b.T @ p
        nxt = q + a.T @ p @ a - a.T @ p @ b @ np.linalg.solve(r + bp @ b, bp @ a)
        nxt = 0.5 * (nxt + nxt.T)
        if not np.isfinite(nxt).all():
            break
        if np.abs(nxt - p).max() <= DARE_TOL * max(1.0, np.abs(nxt).max()):
            return nxt
        p = nxt
    raise ValueError(
        "controller.terminal: the Riccati iteration did not converge "
        "(the linearised error dynamics are not stabilisable at the design twist)"
    )


def lqr_gain(a: np.ndarray, b: np.ndarray, p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``K`` of the LQR law ``a = −K·z`` whose cost-to-go is ``P``."""
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def design_twist(v_mps: float, w_radps: float) -> tuple[float, float]:
    """The reference twist the terminal cost is designed at: ``v`` away from zero."""
    return (math.copysign(max(abs(v_mps), MIN_DESIGN_SPEED_MPS), v_mps), w_radps)
