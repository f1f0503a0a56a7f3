"""Evaluating a leader's predicted trajectory at any number of periods after its stime."""

from __future__ import annotations

import math

import numpy as np

from synform.sim_world.unicycle import step_pose


def state_ahead(
    traj: np.ndarray,
    ahead_steps: float,
    period_s: float,
    max_ahead: float,
    stop_steps: float | None = None,
) -> np.ndarray | None:
    """State ``ahead_steps`` periods after the trajectory's first row, or None.

    Rows are states under zero-order-hold commands, so a fractional step is exact:
    propagate row ``floor(k)`` with its own command. Past the last row the last
    command is held (constant-twist extrapolation) up to ``max_ahead``. Beyond it the
    estimate is None, or with ``stop_steps`` the leader glides to a stop (``glide``).
    """
    if not ahead_steps >= 0.0:  # also NaN
        return None
    if ahead_steps > max_ahead:
        if stop_steps is None:
            return None
        edge = state_ahead(traj, max_ahead, period_s, max_ahead)
        assert edge is not None
        return glide(edge, ahead_steps - max_ahead, stop_steps, period_s)
    last = traj.shape[0] - 1
    k = min(math.floor(ahead_steps), last)
    row = traj[k]
    frac_s = (ahead_steps - k) * period_s
    if frac_s <= 0.0:
        return row.copy()
    x, y, th = step_pose(row[0], row[1], row[2], row[3], row[4], frac_s)
    return np.array([x, y, th, row[3], row[4]])


def glide(row: np.ndarray, tau_steps: float, stop_steps: float, period_s: float) -> np.ndarray:
    """The safe stop past the extrapolation budget: ``tau_steps`` periods after ``row``,
    its twist scaled down linearly to zero over ``stop_steps`` periods.

    Scaling ``v`` and ``ω`` together keeps the path's curvature: the leader is assumed to
    stop *on* its last arc, so followers stop in formation. The distance travelled is the
    arc at the full twist for ``τ − τ²/2T`` periods (``T = stop_steps``), ``T/2`` once stopped.
    """
    g = min(tau_steps / stop_steps, 1.0) if stop_steps > 0.0 else 1.0
    warped = stop_steps * (g - 0.5 * g * g)
    x, y, th = step_pose(row[0], row[1], row[2], row[3], row[4], warped * period_s)
    return np.array([x, y, th, row[3] * (1.0 - g), row[4] * (1.0 - g)])


def preview(
    traj: np.ndarray,
    ahead_steps: float,
    period_s: float,
    n: int,
    max_ahead: float,
    stop_steps: float | None,
) -> np.ndarray:
    """The ``n + 1`` states ``ahead_steps, ahead_steps + 1, …`` periods after the first row:
    what the leader will do over a horizon of ``n`` periods. Past ``max_ahead`` the leader
    glides to a stop with ``stop_steps``, and without it keeps its last command."""
    reach = max_ahead if stop_steps is not None else math.inf
    rows = [state_ahead(traj, ahead_steps + k, period_s, reach, stop_steps) for k in range(n + 1)]
    return np.array(rows)
