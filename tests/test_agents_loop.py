"""The agent's per-instant decisions around its controller (agents/agent_loop.py), pure."""

from __future__ import annotations

import itertools

import pytest

from synform import assembly
from synform.agents.agent_loop import BLIND_TICKS, AgentLoop
from synform.agents.alg1_unified_control import UnifiedAgent
from synform.agents.clock import SkewedClock
from synform.messages import Received
from synform.scenario.loading import load_scenario, resolve_scenario

TRIO = load_scenario(resolve_scenario("chaos_trio"))


def _loop(rid: str, **kw) -> AgentLoop:
    return AgentLoop(UnifiedAgent(assembly.agent_spec(TRIO, rid), epoch=7), SkewedClock(), **kw)


def test_without_a_pose_it_holds_for_the_budget_then_brakes_within_bounds() -> None:
    loop = _loop("leader")
    pose = (0.0, 0.0, 0.0)
    for k in range(20):  # up to speed
        it = loop.instant(k, 0.1 * k, pose)
        pose = (pose[0] + 0.1 * it.command[0], 0.0, 0.0)
    held = loop.core.velocity
    v0 = held[0]
    assert v0 > 0.3
    sent = [loop.instant(20 + k, 2.0 + 0.1 * k, None) for k in range(BLIND_TICKS + 6)]
    # Hold: the held command again (it asks the world for the next pose), then brake.
    assert [it.command for it in sent[:BLIND_TICKS]] == [held] * BLIND_TICKS
    assert all(it.action == "no_pose" and it.message is None for it in sent)
    braking = [it.command[0] for it in sent[BLIND_TICKS:]]
    a = TRIO.controller.a_v_max_mps2 * TRIO.period_s
    steps = [v0, *braking]
    assert all(0.0 <= b <= p and p - b <= a + 1e-9 for p, b in itertools.pairwise(steps))
    assert braking[-1] == 0.0  # stopped
    it = loop.instant(40, 4.0, pose)  # the pose is back: control again, the budget reset
    assert it.action == "control" and it.message is not None and loop.blind == 0


def test_before_its_first_pose_a_robot_has_no_command_to_hold() -> None:
    loop = _loop("f1")
    sent = [loop.instant(k, 0.1 * k, None) for k in range(BLIND_TICKS + 1)]
    assert [it.command for it in sent[:BLIND_TICKS]] == [None] * BLIND_TICKS
    assert sent[-1].command == (0.0, 0.0)  # the safe stop from rest


def test_the_inbox_and_the_clock_faults_are_bounded() -> None:
    leader, f1 = _loop("leader"), _loop("f1", inbox_max=4, clock_faults_max=2)
    msg = leader.instant(0, 0.0, (0.0, 0.0, 0.0)).message
    assert [f1.offer(Received(msg, 0.05)) for _ in range(6)] == [True] * 4 + [False] * 2
    assert [f1.offer_clock_fault(1.0, None) for _ in range(3)] == [True, True, False]
    events = f1.apply_clock_faults(2.5)
    assert [(e.at_s, e.step_s) for e in events] == [(2.5, 1.0), (2.5, 1.0)]
    assert f1.clock.local(3.0) == pytest.approx(3.0 + 2.0) and not f1.clock_faults_pending
    f1.instant(0, 0.0, (-2.0, -1.0, 0.0))  # the inbox is drained by the instant
    assert f1.offer(Received(msg, 0.15))


def test_a_blind_instant_still_feeds_the_leader_source() -> None:
    leader, f1 = _loop("leader"), _loop("f1")
    msg = leader.instant(0, 0.0, (0.0, 0.0, 0.0)).message
    f1.offer(Received(msg, 0.05))
    it = f1.instant(0, 0.0, None)
    assert it.estimate is not None and f1.core.counters["received"] == 1
    tel = f1.telemetry(it, {"x": 1})
    assert tel.action == "no_pose" and tel.command == (0.0, 0.0) and tel.epoch == 7


def test_back_from_an_outage_or_a_restart_it_controls_from_the_measured_velocity() -> None:
    """The world braked the robot to rest while the agent, blind, still believed it moving
    (its brake commands went nowhere): with the actuators' velocity the first command is
    within a·δ of it; a restarted agent's first instant too. Without a blind spell the
    measured velocity is not needed (the agent's own command is what the actuators hold)."""
    scn = load_scenario(resolve_scenario("default"))  # a 1.5 m/s leader, a·δ = 0.5 m/s

    def _loop(rid: str) -> AgentLoop:
        return AgentLoop(UnifiedAgent(assembly.agent_spec(scn, rid), epoch=7), SkewedClock())

    a = scn.controller.a_v_max_mps2 * scn.period_s
    loop, pose = _loop("leader"), (0.0, 0.0, 0.0)
    for k in range(20):
        loop.instant(k, 0.1 * k, pose)
    assert loop.core.velocity[0] > 2 * a
    loop.instant(20, 2.0, None)  # one instant blind: it still believes it moves
    it = loop.instant(21, 2.1, pose, velocity=(0.0, 0.0))
    assert abs(it.command[0]) <= a + 1e-9
    fresh = _loop("leader")  # restarted while its robot still rolls at 0.5 m/s
    it = fresh.instant(0, 0.0, pose, velocity=(0.5, 0.0))
    assert abs(it.command[0] - 0.5) <= a + 1e-9 and it.command[0] > a
    going = loop.core.velocity
    it = loop.instant(22, 2.2, pose, velocity=(9.0, 0.0))  # no blind spell: ignored
    assert abs(it.command[0] - going[0]) <= a + 1e-9
