"""Evaluating a leader's predicted trajectory at any number of periods after its stime."""

from __future__ import annotations

import math

import numpy as np

from synform.sim_world.unicycle import step_pose


def state_ahead(
    traj: np.ndarray, ahead_steps: float, period_s: float, max_ahead: float
) -> np.ndarray | None:
    """State ``ahead_steps`` periods after the trajectory's first row, or None.

    Rows are states under zero-order-hold commands, so a fractional step is exact:
    propagate row ``floor(k)`` with its own command. Past the last row the last
    command is held (constant-twist extrapolation), but never beyond ``max_ahead``.
    """
    if not 0.0 <= ahead_steps <= max_ahead:
        return None
    last = traj.shape[0] - 1
    k = min(math.floor(ahead_steps), last)
    row = traj[k]
    frac_s = (ahead_steps - k) * period_s
    if frac_s <= 0.0:
        return row.copy()
    x, y, th = step_pose(row[0], row[1], row[2], row[3], row[4], frac_s)
    return np.array([x, y, th, row[3], row[4]])
