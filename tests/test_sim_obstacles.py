"""Collision avoidance in closed loop (sim shell, seeded, deterministic): robots that start
in each other's way, a formation through a narrow gap and around an obstacle, and the
default tree with its leader behind its followers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import SimResult, simulate

A_MAX, V_MAX, TOL = 5.0, 2.0, 1e-6


def _run(name: str, overrides: list[str] | None = None) -> dict:
    return simulate(load_scenario(resolve_scenario(name), overrides)).metrics


def _assert_safe(m: dict, obstacles: bool) -> None:
    assert m["collisions"] == 0 and m["collision_events"] == [], m["collision_events"]
    for rid, r in m["robots"].items():
        assert r["min_separation_m"] >= 2 * r["radius_m"] + 0.1, rid
        if obstacles:
            assert r["min_obstacle_clearance_m"] >= 0.05, rid
        else:
            assert r["min_obstacle_clearance_m"] is None
        # Avoidance bends the path, never the actuator bounds.
        assert r["max_abs_dv_dt"] <= A_MAX + TOL and r["max_abs_dw_dt"] <= A_MAX + TOL, rid
        assert r["max_abs_v"] <= V_MAX + TOL and r["max_abs_w"] <= V_MAX + TOL, rid


@pytest.fixture(scope="module")
def crossing() -> dict:
    return _run("crossing")


@pytest.fixture(scope="module")
def obstacles_run() -> SimResult:
    return simulate(load_scenario(resolve_scenario("obstacles")))


@pytest.fixture(scope="module")
def obstacles(obstacles_run: SimResult) -> dict:
    return obstacles_run.metrics


def test_robots_that_start_in_each_others_way_pass_without_contact_and_settle(crossing):
    _assert_safe(crossing, obstacles=False)
    assert crossing["all_settled"]


def test_without_avoidance_the_crossing_robots_come_too_close():
    m = _run("crossing", ["controller.avoid_slots=0"])
    # The scenario is a real test of avoidance: without it, its safety target is missed.
    closest = min(r["min_separation_m"] - 2 * r["radius_m"] for r in m["robots"].values())
    assert m["collisions"] >= 1 or closest < 0.1, closest


def test_the_formation_squeezes_through_the_gap_passes_the_obstacle_and_reforms(obstacles):
    _assert_safe(obstacles, obstacles=True)
    assert obstacles["all_settled"]
    # The obstacles were on the way: the leader came near one, the formation had to deform.
    assert obstacles["robots"]["leader"]["min_obstacle_clearance_m"] < 0.6
    assert any(r["min_obstacle_clearance_m"] < 0.6 for rid, r in obstacles["robots"].items()
               if rid != "leader")  # fmt: skip


def test_the_leader_returns_to_its_path_after_the_detour(obstacles_run: SimResult):
    t = np.asarray(obstacles_run.samples.t_s)
    x, y, th = np.asarray(obstacles_run.samples.poses["leader"]).T
    detour = np.abs(y[(x > 30.0) & (x < 38.0)]).max()  # the obstacle at x = 34 m
    assert detour > 0.5  # it did go round
    back = t >= t[-1] - 10.0  # the last 10 s: on its line y = 0, heading along it
    assert np.abs(y[back]).max() < 0.01 and np.abs(th[back]).max() < 0.01


def test_without_avoidance_the_formation_hits_the_obstacles():
    m = _run("obstacles", ["controller.avoid_slots=0"])
    assert any(e["kind"] == "obstacle" for e in m["collision_events"])


@pytest.mark.parametrize("reference", ["slot", "paper"])
def test_default_with_the_leader_behind_its_followers_is_collision_free(
    tmp_path: Path, reference: str
) -> None:
    # The leader has driven through its followers by 7 s (closest approaches at 4-6 s with
    # either reference over the scenario's 60 s); the slots keep them apart after that.
    out = tmp_path / "m.json"
    res = subprocess.run(
        [sys.executable, "-m", "synform", "sim", "default", "--quiet", "--json", str(out),
         "--set", "robots.leader.pose={x_m=-8.0,y_m=0.0,theta_deg=0.0}",
         "--set", "duration_s=20",
         "--set", f"controller.reference={reference}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    _assert_safe(json.loads(out.read_text()), obstacles=False)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("robots.f1.pose={x_m=0.1,y_m=0.0}", "robots.f1.pose: its footprint overlaps"),
        ("obstacles=[{x_m=0.0,y_m=0.1,radius_m=0.3}]", "robots.leader.pose: the robot starts"),
        ("robots.f2.radius_m=-0.2", "robots.f2.radius_m:"),
    ],
)
def test_impossible_footprints_are_one_line_errors_with_exit_2(override: str, message: str):
    res = subprocess.run(
        [sys.executable, "-m", "synform", "sim", "default", "--quiet", "--set", override],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
