"""The world's watchdog (``sim_world.watchdog``): a lost agent's robot brakes within its
bounds, a live agent's command is held, silences are counted once per spell."""

from __future__ import annotations

import pytest

from synform.messages import CommandMsg
from synform.sim_world.ground_truth import GroundTruth
from synform.sim_world.run_spec import RobotSpec, RunSpec
from synform.sim_world.watchdog import SILENT_PERIODS, Watchdog

SPEC = RunSpec(
    "duo", 0.1, 10.0, {"a": RobotSpec((0.0, 0.0, 0.0)), "b": RobotSpec((0.0, 5.0, 0.0))},
    a_v_max_mps2=2.0,
)  # fmt: skip


def _world() -> tuple[GroundTruth, Watchdog]:
    gt, dog = GroundTruth(SPEC), Watchdog(("a", "b"), 0.1)
    for rid in ("a", "b"):
        assert dog.liveness(rid, True, None) is None  # before T = 0: no event
        gt.command(CommandMsg(rid, 1, 0, 1.0, 0.0), 0.0)
        dog.command(rid, 0.0)
    assert dog.all_alive
    return gt, dog


def test_a_lost_agents_robot_brakes_within_its_bounds_a_live_ones_command_is_held() -> None:
    gt, dog = _world()
    assert dog.liveness("a", False, 0.05) == "robot_lost"
    assert dog.liveness("a", False, 0.06) is None  # no change, no event
    for k in range(1, 10):
        dog.period(gt, 0.1 * k)
        dog.command("b", 0.1 * k)  # b's agent keeps commanding (the same command)
    assert [e["robot"] for e in gt.events if e["event"] == "watchdog_stop"] == ["a"]
    assert gt.world.command("a") == (0.0, 0.0)  # 1 m/s at 2 m/s² · 0.1 s per period: 5 periods
    assert gt.world.command("b") == (1.0, 0.0)
    assert gt.pose("a", 0.9)[0] == pytest.approx(0.1 * (0.8 + 0.6 + 0.4 + 0.2) + 0.1)
    assert dog.liveness("a", True, 1.0) == "robot_alive"


def test_a_silent_agent_is_counted_once_per_spell() -> None:
    gt, dog = _world()
    limit = SILENT_PERIODS * 0.1
    started = [dog.period(gt, 0.1 * k) for k in range(1, 12)]
    # a and b both silent from just past the limit, once each
    assert [(k, s) for k, s in enumerate(started, 1) if s] == [(SILENT_PERIODS + 1, ["a", "b"])]
    dog.command("a", 1.15)
    assert dog.period(gt, 1.2) == []
    assert dog.period(gt, 1.2 + limit + 0.1) == ["a"]  # a second spell
    assert dog.silent_spells == {"a": 2, "b": 1}
    dog.early("a")
    dog.early("nobody")  # an unknown id grows nothing
    assert dog.early_commands == {"a": 1, "b": 0}


def test_after_an_outage_an_agent_whose_token_did_not_come_back_is_lost() -> None:
    gt, dog = _world()
    dog.resume(gt, 2.0)  # both braked from 0 s (the last instant known) to 2 s
    assert gt.world.command("a") == gt.world.command("b") == (0.0, 0.0)
    assert dog.lost_while_down(gt, {"b"}, 2.3) == ["a"]
    assert dog.alive == {"b"}
    assert [(e["event"], e.get("robot")) for e in gt.events if e["t_s"] >= 2.0] == [
        ("world_resumed", None), ("robot_lost", "a"),
    ]  # fmt: skip
    assert dog.period(gt, 2.4) == []  # silences count from the return, and a is not silent
