"""The world and agent processes over a real router, driven through docs/protocol.md only."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import msgpack
import pytest
from runtime_procs import synform

from synform import wire
from synform.messages import CommandMsg, PoseMsg, Sensed
from synform.runtime.transport import Bus, HeldQuery, free_endpoint

LONG_RUN_S = 15  # about how long this module runs: the longest start first (conftest)

SOLO = """
name = "solo"
duration_s = 2.0
obstacles = [{ x_m = 3.0, y_m = 0.0, radius_m = 0.5 }, { x_m = 50.0, y_m = 0.0, radius_m = 0.5 }]
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
"""


def _pose(bus: Bus, rid: str) -> PoseMsg | None:
    replies = bus.get(wire.key_pose("demo", rid), timeout_s=1.0)
    return wire.decode_pose(replies[0][1]) if replies else None


def test_world_obeys_valid_commands_and_counts_bad_ones(procs, tmp_path: Path) -> None:
    path = tmp_path / "solo.toml"
    path.write_text(SOLO)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    out = tmp_path / "run"
    world = procs.start(
        synform("world", "--connect", ep, "--json", str(tmp_path / "m.json"), "--out", str(out))
    )
    with Bus.client([ep], timeout_s=20.0) as bus:
        deadline = time.monotonic() + 20
        while not bus.get(wire.key_scenario("demo"), timeout_s=1.0):
            assert time.monotonic() < deadline
        started = threading.Event()
        rounds: list[PoseMsg] = []
        bus.subscribe(wire.key_pose("demo", "leader"),
                      lambda k, p: (rounds.append(wire.decode_pose(p)), started.set()))  # fmt: skip
        time.sleep(1.0)  # the world is up, but without its robot the run has not started
        assert _pose(bus, "leader") is None
        bus.token(wire.key_alive("demo", "agent/leader"))  # we are the leader's agent
        assert started.wait(20.0)
        # The T = 0 round carries what a reply does: a fresh agent's first instant uses it.
        t0_round = rounds[0]
        assert t0_round.t_s < 0.1 and t0_round.sensed == (Sensed(3.0, 0.0, 0.5),)
        assert t0_round.velocity == (0.0, 0.0)
        p0 = _pose(bus, "leader")
        assert (p0.robot, p0.x_m, p0.y_m) == ("leader", 0.0, 0.0)  # at rest until commanded
        assert p0.sensed == (Sensed(3.0, 0.0, 0.5),)  # its range sensor: the near obstacle
        assert p0.velocity == (0.0, 0.0)  # its actuators' velocity (odometry)
        ahead: list[PoseMsg] = []
        bus.subscribe(wire.key_pose_next("demo", "leader"),
                      lambda k, p: ahead.append(wire.decode_pose(p)))  # fmt: skip
        cmd = bus.publisher(wire.key_cmd("demo", "leader"))
        cmd.put(wire.encode_cmd(CommandMsg("leader", 1, 0, 1.0, 0.0, next_in_s=0.1)))
        for bad in (
            b"\x00garbage",
            msgpack.packb({"v": 1, "kind": "cmd", "robot": "leader", "epoch": 1, "step": 1,
                           "vel": float("nan"), "omega": 0.0}),
            wire.encode_cmd(CommandMsg("f9", 1, 2, 5.0, 0.0)),  # not the key's robot
            wire.encode_cmd(CommandMsg("leader", 1, 0, -3.0, 0.0)),  # stale step
        ):  # fmt: skip
            cmd.put(bad)
        bus.publisher(wire.key_telemetry("demo", "leader")).put(b"\x92\x01")
        time.sleep(0.3)
        p1 = _pose(bus, "leader")
        time.sleep(0.2)
        p2 = _pose(bus, "leader")
        assert 0.1 < p1.x_m < p2.x_m and p1.y_m == 0.0 and p2.theta_rad == 0.0
        assert p1.velocity == p2.velocity == (1.0, 0.0)
        # The pose delivered ahead: the instant after the command's, under that command.
        (a,) = ahead
        assert a.step == 1 and a.velocity == (1.0, 0.0) and a.t_s < p1.t_s
        _, err = world.communicate(timeout=20)
    assert world.returncode == 0, err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["shell"] == "up" and m["duration_s"] == 2.0
    assert m["robots"]["leader"]["ticks"] == 1 and m["robots"]["leader"]["max_abs_v"] == 1.0
    drops = m["runtime"]["world"]["drops"]
    assert drops["cmd_malformed"] == 2 and drops["cmd_wrong_robot"] == 1
    assert drops["cmd_stale"] == 1 and drops["telemetry_malformed"] == 1
    assert m["processes"]["world"] == world.pid
    x_end = float((out / "world.csv").read_text().splitlines()[-1].split(",")[1])
    assert 1.0 < x_end < 2.0  # moved at 1 m/s from its command's arrival until t = 2 s
    clearance = m["robots"]["leader"]["min_obstacle_clearance_m"]
    assert m["collisions"] == 0 and clearance == pytest.approx(3.0 - 0.5 - 0.2 - x_end)


def test_agent_before_the_run_holds_still_waits_on_one_query_and_starts_on_its_answer(
    procs, tmp_path: Path
) -> None:
    """Before T = 0 an agent's pose query waits, held by the world, instead of asking over
    and over: the test plays a world that has not started (it keeps the queries), then
    answers the held one with the T = 0 pose, which starts the agent."""
    path = tmp_path / "solo.toml"
    path.write_text(SOLO)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    with Bus.client([ep], timeout_s=20.0) as bus:
        seen: list[str] = []
        held: list[HeldQuery] = []
        alive, commanded = threading.Event(), threading.Event()
        bus.holding_queryable(wire.key_pose("demo", "*"), lambda k, p, q: held.append(q))
        bus.subscribe("synform/demo/world/cmd/*", lambda k, p: (seen.append(k), commanded.set()))
        bus.subscribe("synform/demo/tx/*", lambda k, p: seen.append(k))
        bus.watch_alive(wire.key_alive("demo", "agent/leader"), lambda k, a: a and alive.set())
        assert bus.get(wire.key_scenario("demo"), timeout_s=20.0)  # the router has all these
        agent = procs.start(synform("agent", "--robot", "leader", "--connect", ep))
        assert alive.wait(30.0)
        deadline = time.monotonic() + 30.0
        while not held:
            assert time.monotonic() < deadline, "the agent never asked for its pose"
            time.sleep(0.01)
        time.sleep(0.5)  # five of its periods: an agent that polled would have asked again
        assert len(held) == 1  # its query waits a second before it asks again
        assert seen == []  # no pose yet: it commands nothing and sends nothing
        pose = PoseMsg("leader", 0.0, 0.0, 0.0, 0.0, velocity=(0.0, 0.0))
        held[-1].answer([(wire.key_pose("demo", "leader"), wire.encode_pose(pose))])
        assert commanded.wait(30.0)
    agent.send_signal(signal.SIGINT)
    _, err = agent.communicate(timeout=10)
    assert agent.returncode == 0, err
    assert "waiting for the world" in err and "Traceback" not in err


def test_agent_refuses_an_unknown_robot(procs, tmp_path: Path) -> None:
    path = tmp_path / "solo.toml"
    path.write_text(SOLO)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    agent = procs.start(synform("agent", "--robot", "nobody", "--connect", ep))
    _, err = agent.communicate(timeout=30)
    assert agent.returncode == 2
    assert "--robot 'nobody': not in scenario 'solo'" in err


def test_an_agent_runs_on_its_own_clock_and_moves_its_robot(procs, tmp_path: Path) -> None:
    path = tmp_path / "solo.toml"
    path.write_text(SOLO)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    world = procs.start(synform("world", "--connect", ep, "--json", str(tmp_path / "m.json")))
    agent = procs.start(
        synform("agent", "--robot", "leader", "--connect", ep,
                "--clock-offset", "1000.25", "--clock-drift-ppm", "500")
    )  # fmt: skip
    reports = []
    with Bus.client([ep], timeout_s=20.0) as bus:
        bus.subscribe(
            wire.key_telemetry("demo", "leader"),
            lambda k, p: reports.append(wire.decode_telemetry(p)),
        )
        _, err = world.communicate(timeout=60)
    assert world.returncode == 0, err
    agent.send_signal(signal.SIGTERM)
    assert agent.wait(timeout=10) == 0
    steps = [r.step for r in reports if r.action == "control"]
    assert steps[:3] == [0, 1, 2]
    # It samples when its own wall clock (offset 1000.25 s) crosses a multiple of 0.1 s,
    # and stamps that clock when it wakes: stime = 1000.3, 1000.4, ... plus its wake-up
    # lateness, which it reports (``jitter_ms``, true time; the 500 ppm drift between the
    # two is 0.5 ms per second of lateness). Less the lateness, exact: no bound on a random
    # wake-up (7.2 ms was seen under the suite's load).
    control = [r for r in reports if r.action == "control"][:5]
    due_s = [r.t_local_s - 1e-3 * r.jitter_ms for r in control]
    assert due_s == pytest.approx([1000.3 + 0.1 * r.step for r in control], abs=1e-3)
    assert all(r.jitter_ms > -1e-6 for r in control)  # never early (up to rounding)
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["processes"]["leader"] == agent.pid
    assert m["robots"]["leader"]["ticks"] >= 15 and m["robots"]["leader"]["max_abs_v"] > 0.5


DUO = """
name = "duo"
duration_s = 2.0
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
[robots.f1]
pose = { x_m = -5.0, y_m = 0.0, theta_deg = 0.0 }
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
"""


def test_require_settle_fails_a_run_whose_follower_never_settled_or_was_lost(
    procs, tmp_path: Path
) -> None:
    """Nobody commands f1 (5 m off its slot for 2 s) and its agent's token goes mid-run:
    --require-settle turns both into exit 1 after the metrics are written."""
    path = tmp_path / "duo.toml"
    path.write_text(DUO)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    world = procs.start(
        synform("world", "--connect", ep, "--require-settle", "--json", str(tmp_path / "m.json"))
    )
    with Bus.client([ep], timeout_s=20.0) as bus, Bus.client([ep], timeout_s=20.0) as f1:
        started = threading.Event()
        bus.subscribe(wire.key_pose("demo", "leader"), lambda k, p: started.set())
        bus.token(wire.key_alive("demo", "agent/leader"))
        f1.token(wire.key_alive("demo", "agent/f1"))
        assert started.wait(20.0)
        f1.close()  # f1's agent dies during the run
        _, err = world.communicate(timeout=20)
    assert world.returncode == 1, err
    assert err.strip().splitlines()[-1] == (
        "synform: error: --require-settle: the run missed its goal: never settled: f1; "
        "lost during the run: f1"
    )
    assert json.loads((tmp_path / "m.json").read_text())["all_settled"] is False
