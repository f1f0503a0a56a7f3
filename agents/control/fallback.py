"""What a robot applies when its MPC solve has not converged: the previous plan shifted by
one period while that plan is still feasible, else braking within the bounds.

A plan is ``(N, 2)`` velocity commands, one per period from now; it is feasible from the
current velocity ``c_-1`` when every command keeps the velocity bounds and every change
``|c_k − c_k−1|`` keeps the acceleration bounds times δ (docs/control.md, "Converged or safe").
"""

from __future__ import annotations

import numpy as np

# Slack of the bound checks [m/s, rad/s]: a converged iterate meets its bounds to the
# primal tolerance (``convergence.TOL_PRIMAL``), not exactly.
BOUND_SLACK = 1e-6


def feasible(
    plan: np.ndarray,
    current: tuple[float, float],
    v_max: tuple[float, float],
    dv_max: tuple[float, float],
) -> bool:
    """``plan`` is finite and keeps ``|c| ≤ v_max`` and ``|Δc| ≤ dv_max`` (per period) from
    the current velocity ``current``. On Python floats: for a 2 × N plan, numpy's per-call
    cost would be most of the solve's overhead; NaN fails every comparison."""
    v_hi, w_hi = v_max[0] + BOUND_SLACK, v_max[1] + BOUND_SLACK
    dv_hi, dw_hi = dv_max[0] + BOUND_SLACK, dv_max[1] + BOUND_SLACK
    v0, w0 = current
    for v, w in plan.tolist():
        if not (
            abs(v) <= v_hi and abs(w) <= w_hi and abs(v - v0) <= dv_hi and abs(w - w0) <= dw_hi
        ):
            return False
        v0, w0 = v, w
    return True


def shifted(plan: np.ndarray) -> np.ndarray:
    """The plan one period on: its commands from the second, the last one held."""
    return np.vstack([plan[1:], plan[-1:]])


def brake(current: tuple[float, float], dv_max: tuple[float, float], n: int) -> np.ndarray:
    """``n`` commands decelerating from ``current`` to a stop at the acceleration bounds."""
    k = np.arange(1, n + 1)[:, None]
    c = np.asarray(current, dtype=float)
    return np.sign(c) * np.maximum(np.abs(c) - k * np.asarray(dv_max), 0.0)
