"""Footprint geometry and contact counting (pure), and the scenario's footprint checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synform.scenario.fields import ScenarioError
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.footprints import Obstacle, footprint_report, surface_distance_m


def test_surface_distance_is_centre_distance_minus_both_radii() -> None:
    assert surface_distance_m((0.0, 0.0), 0.2, (3.0, 4.0), 0.3) == pytest.approx(4.5)
    assert surface_distance_m((0.0, 0.0), 0.5, (0.6, 0.0), 0.5) == pytest.approx(-0.4)


def test_one_contact_is_counted_once_however_long_it_lasts() -> None:
    # b sits still; a passes through it (overlap for several samples), leaves, comes back.
    t = np.arange(9) * 0.1
    ax = np.array([-2.0, -1.0, -0.3, 0.0, 0.3, 1.0, 2.0, 0.1, 2.0])
    pos = {"a": np.c_[ax, np.zeros(9)], "b": np.zeros((9, 2))}
    rep = footprint_report(t, pos, {"a": 0.2, "b": 0.2}, ())
    assert [(e["who"], e["whom"], e["t_s"]) for e in rep.collision_events] == [
        ("a", "b", pytest.approx(0.2)),
        ("a", "b", pytest.approx(0.7)),
    ]
    assert rep.collision_events[0]["overlap_m"] == pytest.approx(0.4)  # centres coincide
    assert rep.min_separation_m == {"a": 0.0, "b": 0.0}
    assert rep.min_obstacle_clearance_m == {"a": None, "b": None}


def test_touching_without_overlap_is_no_contact_and_clearance_is_surface_to_surface() -> None:
    t = [0.0, 0.1]
    pos = {"a": np.array([[0.0, 0.0], [0.0, 0.0]]), "b": np.array([[0.4, 0.0], [1.0, 0.0]])}
    obs = (Obstacle(0.0, 1.5, 1.0), Obstacle(0.0, -3.0, 0.5))
    rep = footprint_report(t, pos, {"a": 0.2, "b": 0.2}, obs)
    assert rep.collision_events == []
    assert rep.min_separation_m["a"] == pytest.approx(0.4)
    assert rep.min_obstacle_clearance_m["a"] == pytest.approx(0.3)  # 1.5 - 1.0 - 0.2
    b_clear = min(math.hypot(1.0, 1.5), math.hypot(0.4, 1.5)) - 1.2
    assert rep.min_obstacle_clearance_m["b"] == pytest.approx(b_clear)


def test_robot_into_obstacle_is_an_event_naming_the_obstacle() -> None:
    t = [0.0, 0.1, 0.2]
    pos = {"a": np.array([[0.0, 0.0], [0.9, 0.0], [0.0, 0.0]])}
    rep = footprint_report(t, pos, {"a": 0.2}, (Obstacle(2.0, 0.0, 1.0),))
    assert len(rep.collision_events) == 1
    ev = rep.collision_events[0]
    assert (ev["who"], ev["whom"], ev["kind"], ev["t_s"]) == ("a", "obstacles.0", "obstacle", 0.1)
    assert rep.min_obstacle_clearance_m["a"] == pytest.approx(-0.1)
    assert rep.min_separation_m["a"] is None  # no other robot


def _pair(**extra: object) -> dict:
    robots = {
        "leader": {"reference": {"v_mps": 1.0, "w_radps": 0.0}},
        "f1": {"leader": "leader", "rho_m": 1.0, "phi_deg": 0.0, "pose": {"x_m": -1.0}},
    }
    return {"robots": robots, **extra}


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda s: s["robots"]["f1"].update(pose={"x_m": -0.3}), "robots.f1.pose: its footprint"),
        (lambda s: s["robots"]["f1"].update(radius_m=-0.1), "robots.f1.radius_m"),
        (lambda s: s["robots"]["f1"].update(sensing_range_m=-1), "robots.f1.sensing_range_m"),
        (lambda s: s.update(obstacles=[{"x_m": 3, "y_m": 0, "radius_m": -1}]), "obstacles.0"),
        (
            lambda s: s.update(obstacles=[{"x_m": -1.5, "y_m": 0.0, "radius_m": 0.4}]),
            "robots.f1.pose: the robot starts inside obstacles.0",
        ),
    ],
)
def test_bad_footprints_are_one_line_errors(change, needle: str) -> None:
    raw = _pair()
    change(raw)
    with pytest.raises(ScenarioError, match=needle) as exc:
        scenario_from_dict(raw)
    assert "\n" not in str(exc.value)


def test_a_valid_scenario_with_obstacles_loads() -> None:
    scn = scenario_from_dict(_pair(obstacles=[{"x_m": 3.0, "y_m": 0.0, "radius_m": 0.5}]))
    assert scn.obstacles[0].radius_m == 0.5
    assert scn.robots["f1"].radius_m == 0.2


def test_the_range_sensor_sees_what_is_within_range_nearest_first() -> None:
    from synform.sim_world.run_spec import RobotSpec, RunSpec
    from synform.sim_world.sensing import sense
    from synform.sim_world.world import World

    robots = {
        "a": RobotSpec((0.0, 0.0, 0.0), sensing_range_m=2.0),
        "b": RobotSpec((2.3, 0.0, math.pi / 2), leader="a"),  # surface gap 1.9: seen
        "c": RobotSpec((0.0, -2.5, 0.0), leader="a"),  # gap 2.1: not seen
    }
    spec = RunSpec("s", 0.1, 1.0, robots, obstacles=(Obstacle(-1.5, 0.0, 0.5),))  # gap 0.8
    world = World({rid: r.pose for rid, r in robots.items()})
    world.apply("b", 0.0, (1.0, 0.0))
    seen = sense(spec, world, "a", 0.0)
    assert [(s.x_m, s.radius_m) for s in seen] == [(-1.5, 0.5), (2.3, 0.2)]
    assert seen[1].vx_mps == pytest.approx(0.0, abs=1e-12) and seen[1].vy_mps == 1.0
    assert (seen[0].vx_mps, seen[0].vy_mps) == (0.0, 0.0)  # obstacles are at rest


@pytest.mark.parametrize(
    ("controller", "avoid_slots", "senses"),
    [("mpc", 4, True), ("mpc", 0, False), ("io_linearization", 4, False)],
)
def test_only_a_robot_whose_controller_avoids_gets_a_sensor_reading(
    controller: str, avoid_slots: int, senses: bool
) -> None:
    from synform import assembly
    from synform.sim_world.sensing import sense
    from synform.sim_world.world import World

    raw = _pair(obstacles=[{"x_m": 3.0, "y_m": 0.0, "radius_m": 0.5}])
    raw["controller"] = {"avoid_slots": avoid_slots}
    raw["robots"]["f1"]["controller"] = controller  # the root runs the MPC always
    spec = assembly.run_spec(scenario_from_dict(raw))
    assert spec.robots["f1"].senses is senses
    world = World({rid: r.pose for rid, r in spec.robots.items()})
    assert bool(sense(spec, world, "f1", 0.0)) is senses  # the obstacle is in range
