"""The agent process's shell logic without a router: a stand-in bus records what it puts,
and the test hands it the world's poses (docs/protocol.md, "pose"); where a first pose
puts an agent on the run's clock (``run_start``, pure)."""

from __future__ import annotations

import time

import pytest

from synform import assembly, wire
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.messages import PoseMsg
from synform.runtime.agent_process import AgentProcess, run_start
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.tools.bench.tick import MemoryBus

TRIO = load_scenario(resolve_scenario("chaos_trio"))  # a 0.5 m/s leader, a·δ = 0.5 m/s


def _agent(rid: str) -> tuple[AgentProcess, MemoryBus]:
    bus = MemoryBus()
    proc = AgentProcess(bus, TRIO, rid, assembly.robot_clock(TRIO, rid))  # type: ignore[arg-type]
    return proc, bus


def _deliver(bus: MemoryBus, pose: PoseMsg) -> None:
    """The world's pose delivered ahead for ``pose.step`` (``world/pose_next/<robot>``)."""
    key = wire.key_pose_next(TRIO.fleet, pose.robot)
    bus.at[key].queued.append((key, wire.encode_pose(pose)))


@pytest.mark.parametrize(("velocity", "v_lo", "v_hi"), [((1.5, 0.0), 1.0, 2.0), (None, 0.0, 0.5)])
def test_the_first_instant_controls_from_the_velocity_the_pose_carries(
    velocity: tuple[float, float] | None, v_lo: float, v_hi: float
) -> None:
    """A restarted leader whose robot still rolls at 1.5 m/s: with the pose's velocity its
    first command stays within a·δ = 0.5 m/s of it; a pose without one (an older world)
    leaves it starting from rest."""
    proc, bus = _agent("leader")
    _deliver(bus, PoseMsg("leader", 3.0, 0.0, 0.0, 30.0, step=0, velocity=velocity))
    proc.instant_at(0, 30.0)
    (payload,) = bus.at[wire.key_cmd(TRIO.fleet, "leader")].sent
    v = wire.decode_cmd(payload).v_mps
    assert v_lo - 1e-9 <= v <= v_hi + 1e-9


@pytest.mark.parametrize(
    ("rid", "subscribed", "sent"),
    [("f2", True, 1), ("f2", False, 0), ("f1", True, 1), ("f1", False, 1)],
)
def test_a_leafs_trajectory_goes_out_only_while_anyone_subscribes_it(
    rid: str, subscribed: bool, sent: int
) -> None:
    """A leaf follower's trajectory (no link carries it, no monitor watches) is not sent;
    a leader's (f1 leads f2) is, whatever the matching status says; the command is, either
    way."""
    proc, bus = _agent(rid)
    tx = bus.at[wire.key_tx(TRIO.fleet, rid)]
    tx.subscribed = subscribed
    _deliver(bus, PoseMsg(rid, -1.0, 0.0, 0.0, 0.0, step=0))
    proc.instant_at(0, 0.0)
    assert len(tx.sent) == sent
    assert len(bus.at[wire.key_cmd(TRIO.fleet, rid)].sent) == 1


@pytest.mark.parametrize(
    ("t_s", "velocity", "queries"),
    [(0.0004, (0.0, 0.0), 0), (0.0004, (0.3, 0.0), 1), (0.0004, None, 1), (25.03, (0.0, 0.0), 1)],
)
def test_a_fresh_runs_first_instant_uses_the_pose_that_started_the_agent(
    t_s: float, velocity: tuple[float, float] | None, queries: int
) -> None:
    """A pose of the run's first period with its robot at rest is where the robot still is
    at the first instant: no query. A moving robot, a pose without a velocity or a later
    pose (a restart) is queried for."""
    proc, bus = _agent("f1")
    key = wire.key_pose(TRIO.fleet, "f1")  # the world's pose publication starts the agent
    bus.at[key].callback(
        key, wire.encode_pose(PoseMsg("f1", -1.0, 0.0, 0.0, t_s, velocity=velocity))
    )
    proc.instant_at(0, t_s)
    assert proc.pose_queries == queries
    # The stand-in's query answers nothing: only a seeded instant has a pose to command from.
    assert len(bus.at[wire.key_cmd(TRIO.fleet, "f1")].sent) == 1 - queries


def test_a_fresh_run_starts_every_agent_with_the_run() -> None:
    """The world's T = 0 round (its ``t``: the world's wake-up lateness) places T = 0 at the
    pose's arrival minus ``t``, and the first instant where the wall clock first reaches a
    multiple of δ from T = 0, as the sim starts it: with offset 0 that is T = 0 itself."""
    for offset_s in (0.0, 1.37):
        clock = SkewedClock(offset_s, 20.0)
        t0, mono0 = run_start(clock, 0.1, 1000.0, 0.0004)
        assert t0 == pytest.approx(999.9996, abs=1e-12)
        assert mono0 == first_tick_mono(clock, 0.1, 0.0)
    assert run_start(SkewedClock(), 0.1, 1000.0, 0.0004)[1] == 0.0


@pytest.mark.parametrize("t_s", [25.0321, 54.75, 84.0999])
def test_a_restarted_agent_samples_on_its_robots_running_clock(t_s: float) -> None:
    """Restarted at true time ``t_s`` (its first pose's ``t``), the agent's first instant is
    the next one at which its robot's wall clock, running all along, reaches a multiple of
    δ: on the grid of the first incarnation's instants (the same phase), not before ``t_s``
    and less than δ after it."""
    clock = assembly.robot_clock(TRIO, "f1")  # offset 1.37 s, 20 ppm
    delta = TRIO.period_s
    _, first = run_start(clock, delta, 500.0, 0.0004)
    t0, mono0 = run_start(clock, delta, 500.0 + t_s, t_s)
    assert t0 == pytest.approx(500.0)  # the same T = 0 as the first incarnation's
    k = (mono0 - first) / delta
    assert k == pytest.approx(round(k), abs=1e-6)
    true_s = clock.true_at_mono(mono0)
    assert t_s <= true_s < t_s + delta
    assert clock.local(true_s) / delta == pytest.approx(round(clock.local(true_s) / delta))


def test_the_first_pose_places_the_agent_on_the_run_clock() -> None:
    """A pose publication of another robot or garbage starts nothing; the agent's own,
    computed at the world's T = 25 s, sets its true time to 25 s at its arrival."""
    proc, _ = _agent("f1")
    key = wire.key_pose(TRIO.fleet, "f1")
    proc._on_pose_published(key, b"\x00garbage")
    proc._on_pose_published(key, wire.encode_pose(PoseMsg("f2", 0.0, 0.0, 0.0, 25.0)))
    assert proc._t0 is None and not proc._started.is_set()
    before = time.monotonic()
    proc._on_pose_published(key, wire.encode_pose(PoseMsg("f1", 0.0, 0.0, 0.0, 25.0)))
    after = time.monotonic()
    assert proc._t0 is not None and proc._started.is_set()
    assert before - 25.0 <= proc._t0 <= after - 25.0
    true_s = proc._true_s()
    assert 25.0 <= true_s <= 25.0 + time.monotonic() - before
    # Its instants follow from T = 25 s on: the first is the next multiple of δ of its
    # wall clock.
    assert proc._mono0 == first_tick_mono(proc.loop.clock, TRIO.period_s, 25.0)
