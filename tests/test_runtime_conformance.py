"""Conformance: a stand-in follower and a monitor written from docs/protocol.md alone
(tests/conformance/, zenoh + msgpack, no synform codec) join a real fleet over a real
router: emulator, world and a synform leader. A third robot misbehaves on purpose (a
command before T = 0, ticks without telemetry, then silence) and the world must count it.

Bounds: the stand-in's error decays as exp(-t) (gain 1/s) from at most 2.5 m once it has
its leader's state, so it is below the 0.1 m threshold ≈ 3.2 s later (more while its
commands are clipped at v_max); 6 s after its first leader state leaves slack for load.
The monitor's error at a round published at ``t`` may differ from the world's grid sample
at k·δ only by what the formation moved in between: at most ``6 m/s · (t − k·δ)``
(follower ≤ 2 m/s, slot ≤ v_max + ρ·ω_max = 4 m/s), a deterministic bound.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from conformance.monitor import Monitor
from conformance.wire_min import key, pack, session, unpack
from doc_keys import check_metrics_keys
from runtime_procs import Lines, synform

from synform.runtime.transport import free_endpoint

LONG_RUN_S = 15  # about how long this module runs: the longest start first (conftest)

SCENARIO = """
name = "conformance"
duration_s = 12.0
steady_window_s = 4.0
period_s = 0.1
[controller]
d_m = 0.2
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
[robots.f1]
leader = "leader"
rho_m = 1.0
phi_deg = 30.0
delay_mode = "none"
pose = { x_m = -3.0, y_m = -1.0, theta_deg = 20.0 }
[robots.f3]
leader = "leader"
rho_m = 1.0
phi_deg = -30.0
delay_mode = "none"
pose = { x_m = -1.0, y_m = 0.5, theta_deg = 0.0 }
"""
SPEED_BOUND_MPS = 6.0
SETTLE_S = 6.0  # from its first leader state: ln(2.5 m / 0.1 m) = 3.2 s at gain 1/s, + slack
F3_COMMANDS = 10  # then it falls silent


def _misbehave(endpoint: str, fleet: str, world_log: Lines, stop: threading.Event) -> None:
    """Robot f3: a command before T = 0 (confirmed counted before its token exists, so it
    cannot reach the world after the start), then ``F3_COMMANDS`` commands, one per round,
    without telemetry, then silence with its token held."""
    s = session(endpoint)
    try:
        cmd = s.declare_publisher(key(fleet, "world/cmd/f3"))
        # The world subscribes to commands before it declares its token.
        while not [r for r in s.liveliness().get(key(fleet, "alive/world"), timeout=1.0) if r.ok]:
            if stop.is_set():
                return
        cmd.put(pack("cmd", robot="f3", epoch=1, step=0, vel=0.5, omega=0.0))
        world_log.wait_for("cmd_before_start", 30)
        token = s.liveliness().declare_token(key(fleet, "alive/agent/f3"))
        rounds = threading.Semaphore(0)
        s.declare_subscriber(key(fleet, "world/pose/f3"), lambda _s: rounds.release())
        for step in range(1, F3_COMMANDS + 1):
            while not rounds.acquire(timeout=0.1):
                if stop.is_set():
                    return
            cmd.put(pack("cmd", robot="f3", epoch=1, step=step, vel=0.5, omega=0.0))
        stop.wait()
        token.undeclare()
    finally:
        s.close()


def _world_csv(path: Path) -> list[dict[str, float]]:
    with path.open() as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


@pytest.mark.timeout(300)
def test_a_stand_in_agent_and_monitor_join_a_real_fleet(procs, tmp_path: Path) -> None:
    path = tmp_path / "conformance.toml"
    path.write_text(SCENARIO)
    ep = free_endpoint()
    out = tmp_path / "run"
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    world = procs.start(synform("world", "--connect", ep, "--out", str(out), "--duration", "12"))
    world_log = Lines(world.stderr)
    leader = procs.start(synform("agent", "--robot", "leader", "--connect", ep))
    stand_in = procs.start(
        [sys.executable, "-m", "conformance.agent", "--connect", ep, "--robot", "f1"],
        cwd=Path(__file__).resolve().parent,
    )
    s = session(ep)
    replies = []
    while not replies:
        replies = [r.ok for r in s.get("synform/*/scenario", timeout=5.0) if r.ok]
    served = unpack(replies[0].payload.to_bytes(), "scenario")["scenario"]
    mon = Monitor(ep, served)
    stop = threading.Event()
    bad = threading.Thread(target=_misbehave, args=(ep, served["fleet"], world_log, stop))
    bad.start()
    try:
        try:
            assert world.wait(timeout=240) == 0, world_log.text()
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the world did not end:\n{world_log.text()}") from None
    finally:
        stop.set()
        bad.join(10)
        for p in (leader, stand_in):
            p.send_signal(signal.SIGTERM)
    assert stand_in.wait(timeout=10) == 0, stand_in.stderr.read()
    leader.wait(timeout=10)
    errors = mon.errors()
    mon.close()
    s.close()
    log = world_log.finish()

    m = json.loads((out / "metrics.json").read_text())
    check_metrics_keys(m, "up")  # docs/metrics.md lists exactly what an up run emits
    f1 = m["robots"]["f1"]
    # The stand-in settles within SETTLE_S of its first leader state and stays settled; it
    # reported every tick.
    with (out / "ticks" / "f1.csv").open() as f:
        first = min(float(r["t_true_s"]) for r in csv.DictReader(f) if r["status"] == "fresh")
    assert f1["settle_time_s"] is not None and f1["settle_time_s"] <= first + SETTLE_S, (first, f1)
    # Still settled at the end. Not tighter: without delay compensation the stand-in lags
    # its leader by v times the age of the state it uses, up to δ plus the delivery
    # latency (seen 0.051 m beside two other fleets).
    assert f1["final_error_m"] < m["settle_threshold_m"], f1
    assert m["runtime"]["f1"]["ticks_without_report"] == 0
    # The root's delay_mode is the served one.
    assert m["robots"]["leader"]["delay_mode"] == served["robots"]["leader"]["delay_mode"]
    # Misbehaviour counted and named once.
    f3 = m["runtime"]["f3"]
    assert f3["commands_before_start"] == 1
    assert f3["ticks_without_report"] == F3_COMMANDS
    assert f3["silent_spells"] >= 1 and "robot f3: alive but no command" in log
    assert "robot f3: 10 of 10 ticks without telemetry" in log

    # The monitor: every pose of a round shares t; t is the publication time (never before
    # the grid instant it belongs to), and its errors are the world's.
    grid = _world_csv(out / "world.csv")
    period = served["period_s"]
    matched = 0
    for t, errs in errors.items():
        # A round is published at or after its grid instant (the world's loop wakes at the
        # instant, then reads the time), on a loaded machine over half a period after it:
        # its instant is the last one at or before t.
        k = math.floor(t / period + 1e-9)
        if k >= len(grid):
            continue
        lag = max(t - k * period, 0.0)
        for rid, e in errs.items():
            world_e = grid[k][f"{rid}_formation_error_m"]
            assert abs(e - world_e) <= SPEED_BOUND_MPS * lag + 1e-9, (t, rid, e, world_e)
        matched += 1
    assert matched >= 0.9 * len(grid), (matched, len(grid))
    assert math.isclose(grid[-1]["f1_formation_error_m"], f1["final_error_m"])
