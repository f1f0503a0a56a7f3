"""Evaluating a leader's predicted trajectory at any number of periods after its stime."""

from __future__ import annotations

import math
from collections.abc import Sequence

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
    row = _row_ahead(traj.tolist(), ahead_steps, period_s, max_ahead, stop_steps)
    return None if row is None else np.array(row)


Row = tuple[float, float, float, float, float]


def _row_ahead(
    rows: list[list[float]],
    ahead_steps: float,
    period_s: float,
    max_ahead: float,
    stop_steps: float | None = None,
) -> Row | None:
    """:func:`state_ahead` on the rows as Python floats (a numpy scalar per use costs
    more than the arithmetic; the values are the same)."""
    if not ahead_steps >= 0.0:  # also NaN
        return None
    if ahead_steps > max_ahead:
        if stop_steps is None:
            return None
        edge = _row_ahead(rows, max_ahead, period_s, max_ahead)
        assert edge is not None
        return glide(edge, ahead_steps - max_ahead, stop_steps, period_s)
    k = min(math.floor(ahead_steps), len(rows) - 1)
    x, y, th, v, w = rows[k]
    frac_s = (ahead_steps - k) * period_s
    if frac_s <= 0.0:
        return (x, y, th, v, w)
    return (*step_pose(x, y, th, v, w, frac_s), v, w)


def glide(row: Sequence[float], tau_steps: float, stop_steps: float, period_s: float) -> Row:
    """The safe stop past the extrapolation budget: ``tau_steps`` periods after ``row``,
    its twist scaled down linearly to zero over ``stop_steps`` periods.

    Scaling ``v`` and ``ω`` together keeps the path's curvature: the leader is assumed to
    stop *on* its last arc, so followers stop in formation. The distance travelled is the
    arc at the full twist for ``τ − τ²/2T`` periods (``T = stop_steps``), ``T/2`` once stopped.
    """
    x, y, th, v, w = row
    g = min(tau_steps / stop_steps, 1.0) if stop_steps > 0.0 else 1.0
    warped = stop_steps * (g - 0.5 * g * g)
    return (*step_pose(x, y, th, v, w, warped * period_s), v * (1.0 - g), w * (1.0 - g))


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
    rows = traj.tolist()
    return np.array(
        [_row_ahead(rows, ahead_steps + k, period_s, reach, stop_steps) for k in range(n + 1)]
    )
