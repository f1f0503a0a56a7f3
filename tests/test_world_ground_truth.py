"""The world process's ground truth (pure): commands act from their arrival, samples sit on
the grid, and phase errors come from the leader's own tick times."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from synform import assembly
from synform.messages import CommandMsg, Telemetry
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.ground_truth import GroundTruth, tick_time_at

SCN = scenario_from_dict(
    {
        "name": "pair",
        "duration_s": 1.0,
        "robots": {
            "leader": {"reference": {"v_mps": 1.0, "w_radps": 0.0}},
            "f1": {"leader": "leader", "rho_m": 1.0, "phi_deg": 0.0, "pose": {"x_m": -1.0}},
        },
    }
)
TEL = Telemetry(
    robot="f1", epoch=1, step=0, pid=1, t_local_s=0.0, action="control", status="fresh",
    error=(0.0, 0.0, 0.0), command=(0.0, 0.0), seq_used=None, ahead_steps=None, idx=None,
    syn_point=False, solve_ms=0.3, jitter_ms=0.0, pose_rtt_ms=0.4, tick_ms=1.0,
    deadline_misses=0, skipped_ticks=0, counters={"received": 0}, cpu_s=0.0, rss_mb=1.0,
)  # fmt: skip


def test_a_command_moves_the_robot_from_its_arrival_on() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    assert gt.command(CommandMsg("leader", 1, 0, 1.0, 0.0), 0.2) is None
    x, y, th = gt.pose("leader", 0.7)
    assert x == pytest.approx(0.5) and y == pytest.approx(0.0) and th == pytest.approx(0.0)


def test_a_pose_delivered_ahead_is_the_pose_the_world_has_then() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    gt.command(CommandMsg("leader", 1, 0, 1.0, 0.5), 0.2)
    ahead = gt.pose_ahead("leader", 0.3)
    gt.advance(0.25)  # grid samples in between change nothing
    assert gt.pose("leader", 0.3) == ahead
    assert ahead != gt.pose("leader", 0.31)


def test_grid_samples_keep_the_motion_they_had_at_their_time() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    gt.command(CommandMsg("leader", 1, 0, 1.0, 0.0), 0.0)
    gt.command(CommandMsg("leader", 1, 1, 0.0, 0.0), 0.25)  # stops, samples 0.1, 0.2 taken first
    gt.advance(0.5)
    xs = [p[0] for p in gt.samples.poses["leader"]]
    assert gt.samples.t_s == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert xs == pytest.approx([0.0, 0.1, 0.2, 0.25, 0.25, 0.25])
    # f1 sits 1 m behind a leader at rest with rho = 1, phi = 0: no formation error
    assert gt.samples.formation_error_m["f1"][0] == pytest.approx(0.0)


def test_stale_commands_are_dropped_a_new_epoch_is_not() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    assert gt.command(CommandMsg("leader", 1, 5, 1.0, 0.0), 0.1) is None
    assert gt.command(CommandMsg("leader", 1, 5, 2.0, 0.0), 0.2) == "stale"
    assert gt.command(CommandMsg("leader", 1, 4, 2.0, 0.0), 0.2) == "stale"
    assert gt.command(CommandMsg("ghost", 1, 9, 2.0, 0.0), 0.2) == "unknown_robot"
    assert gt.command(CommandMsg("leader", 2, 0, 0.0, 0.0), 0.3) is None  # restarted
    assert gt.pose("leader", 0.9)[0] == pytest.approx(0.2)


def test_record_joins_telemetry_even_when_it_overtakes_its_command() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    gt.telemetry(replace(TEL, step=0, counters={"received": 1}))  # before its command
    gt.command(CommandMsg("f1", 1, 0, 0.5, 0.0), 0.05)
    gt.command(CommandMsg("f1", 1, 1, 0.6, 0.0), 0.15)
    gt.telemetry(replace(TEL, step=1, counters={"received": 2}, syn_point=True, seq_used=0))
    gt.command(CommandMsg("f1", 1, 20, 0.6, 0.0), 2.0)  # after the end: not recorded
    gt.telemetry(replace(TEL, step=20, counters={"received": 99}))
    rec = gt.record()
    rows = rec.ticks["f1"]
    assert [r.step for r in rows] == [0, 1]
    assert [r.v_cmd for r in rows] == [0.5, 0.6]
    assert rows[0].x == pytest.approx(-1.0) and rows[1].x == pytest.approx(-1.0 + 0.05)
    assert rec.counters["f1"] == {"received": 2}  # as of its last tick in the run
    assert [e["event"] for e in rec.events] == ["syn_point"]


def test_phase_error_uses_the_leaders_tick_times() -> None:
    gt = GroundTruth(assembly.run_spec(SCN))
    for k in range(8):  # the leader samples at 0.013 + k * 0.1
        gt.command(CommandMsg("leader", 3, k, 1.0, 0.0), 0.013 + 0.1 * k)
        if k == 6:  # f1 at 0.65 uses the leader's seq 1 evaluated 5 periods ahead = step 6
            gt.command(CommandMsg("f1", 1, 0, 0.0, 0.0), 0.65)
            gt.telemetry(replace(TEL, seq_used=1, ahead_steps=5.0))
    (row,) = gt.record().ticks["f1"]
    assert row.phase_error_s == pytest.approx(0.65 - 0.613)


def test_tick_time_interpolates_inside_and_extrapolates_outside() -> None:
    steps = np.array([0.0, 1.0, 3.0, 4.0])
    times = np.array([0.0, 0.1, 0.3, 0.4])
    assert tick_time_at(steps, times, 2.0) == pytest.approx(0.2)  # a skipped step
    assert tick_time_at(steps, times, 2.5) == pytest.approx(0.25)
    assert tick_time_at(steps, times, 6.0) == pytest.approx(0.6)
    assert tick_time_at(steps, times, -1.0) == pytest.approx(-0.1)
    assert math.isfinite(tick_time_at(np.array([4.0]), np.array([0.4]), 9.0))
