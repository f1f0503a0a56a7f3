"""Reading a leader's prediction past its end: held command, budget, glide to a stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.agents.delay.prediction import glide, preview, state_ahead
from synform.sim_world.unicycle import rollout, step_pose

DT = 0.1
TRAJ = rollout((1.0, -2.0, 0.3), np.tile([1.5, 0.1], (10, 1)), DT)  # rows 0..10


def test_past_the_rows_the_last_command_is_held_up_to_the_budget() -> None:
    s = state_ahead(TRAJ, 14.5, DT, 15)
    assert s is not None
    np.testing.assert_allclose(s[:3], step_pose(*TRAJ[10, :3], 1.5, 0.1, 4.5 * DT), atol=1e-12)
    assert state_ahead(TRAJ, 15.5, DT, 15) is None  # the paper's brake: nothing past it


def test_past_the_budget_the_leader_glides_to_a_stop_on_its_arc() -> None:
    stop = 20.0  # periods
    edge = state_ahead(TRAJ, 15, DT, 15)
    states = [state_ahead(TRAJ, 15 + k, DT, 15, stop) for k in range(0, 31)]
    assert all(s is not None for s in states)
    np.testing.assert_allclose(states[0], edge, atol=1e-12)  # continuous at the budget
    speeds = np.array([s[3] for s in states])
    np.testing.assert_allclose(speeds[:21], 1.5 * (1 - np.arange(21) / stop), atol=1e-12)
    assert np.all(speeds[20:] == 0.0) and np.all([s[4] == 0.0 for s in states[20:]])
    # Curvature kept: every state lies on the arc through the edge with radius v/ω = 15 m.
    cx = edge[0] - 15.0 * math.sin(edge[2])
    cy = edge[1] + 15.0 * math.cos(edge[2])
    for s in states:
        assert math.hypot(s[0] - cx, s[1] - cy) == pytest.approx(15.0, abs=1e-9)
    # Distance covered: the ramp's area, v·T·δ/2, then it stays put.
    arc = 15.0 * (states[-1][2] - edge[2])
    assert arc == pytest.approx(1.5 * stop * DT / 2, abs=1e-9)
    np.testing.assert_allclose(states[25], states[30], atol=1e-12)


def test_the_glide_decelerates_within_a_gentle_bound() -> None:
    row = np.array([0.0, 0.0, 0.0, 2.0, 1.0])
    v = [glide(row, k, 20.0, DT)[3] for k in range(25)]
    assert max(abs(np.diff(v))) / DT == pytest.approx(2.0 / (20 * DT))


def test_preview_gives_the_rows_of_the_horizon_and_continues_the_stop() -> None:
    rows = preview(TRAJ, 3.0, DT, 10, 15, None)
    np.testing.assert_allclose(rows[:8], TRAJ[3:11], atol=1e-12)
    assert rows.shape == (11, 5) and np.all(rows[:, 3] == 1.5)  # held past the end
    rows = preview(TRAJ, 10.0, DT, 10, 15, 20.0)
    assert rows[5, 3] == 1.5 and rows[10, 3] == pytest.approx(1.5 * (1 - 5 / 20))
