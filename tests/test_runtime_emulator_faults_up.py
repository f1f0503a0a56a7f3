"""Faults in a live `synform up` run: a `synform fault set` during the run and the
scenario's fault window both reach the run folder's events.jsonl, and metrics.json carries
the emulator's per-link stats under "links", as the sim shell's does.

The test waits for conditions, not for times: for the run's true time (the world's pose
replies) to pass the window, for the emulator to count a loss drop, each with a deadline
far above what it takes (WAIT_S); the run lasts long enough for two `synform fault` calls
under load (each starts an interpreter and a Zenoh session: seconds on a loaded machine,
where the two calls and the waits between them have taken 17 s: 30 s of run leaves 10 s
above that on top of the 2.5 s the first call waits for)."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

from runtime_procs import Lines, synform

from synform import wire
from synform.runtime.transport import Bus, free_endpoint

LONG_RUN_S = 33  # about how long this module runs: the longest start first (conftest)

WAIT_S = 60.0
DURATION_S = 30.0
SCENARIO = f"""
name = "faults_up"
duration_s = {DURATION_S}
period_s = 0.1
[network]
dmin_s = 0.0
dmax_s = 0.3
delay = {{ dist = "uniform_steps", min_steps = 0, max_steps = 3 }}
[[network.faults]]
match = "leader->f1"
at_s = 1.0
for_s = 1.0
partition = true
[robots.leader]
reference = {{ v_mps = 1.0, w_radps = 0.0 }}
[robots.f1]
pose = {{ x_m = -2.0, y_m = -1.0, theta_deg = 0.0 }}
leader = "leader"
rho_m = 1.0
phi_deg = 30.0
"""


def _wait_until(cond, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {WAIT_S} s"
        time.sleep(0.05)


def _true_s(bus: Bus) -> float:
    replies = bus.get(wire.key_pose("demo", "leader"), 1.0)
    return max((wire.decode_pose(p).t_s for _, p in replies), default=-1.0)


def _loss_drops(bus: Bus) -> int:
    replies = bus.get(wire.key_emulator_stats("demo"), 1.0)
    stats = [wire.decode_emulator_stats(p)["links"]["leader->f1"] for _, p in replies]
    return max((s.get("dropped_loss", 0) for s in stats), default=0)


def _fault(ep: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        synform("fault", "--connect", ep, "--timeout", str(WAIT_S), *args),
        capture_output=True,
        text=True,
        timeout=2 * WAIT_S,
    )


def test_fault_changes_and_windows_reach_the_run_folder(procs, tmp_path: Path) -> None:
    path = tmp_path / "faults_up.toml"
    path.write_text(SCENARIO)
    ep, out = free_endpoint(), tmp_path / "run"
    up = procs.start(synform("up", str(path), "--listen", ep, "--out", str(out), "--quiet"))
    err = Lines(up.stderr)
    err.wait_for("all processes up", timeout_s=90)
    with Bus.client([ep], timeout_s=WAIT_S) as bus:
        _wait_until(lambda: _true_s(bus) >= 2.5, "true time past the window")
        res = _fault(ep, "set", "leader->f1", "loss=1")
        assert res.returncode == 0, res.stderr
        _wait_until(lambda: _loss_drops(bus) > 0, "loss drop")
        res = _fault(ep, "clear")
        assert res.returncode == 0, res.stderr
    up.stdout.read()
    assert up.wait(timeout=120) == 0, err.finish()
    assert procs.leftovers() == []

    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    for kind in ("fault_start", "fault_end", "fault_set", "fault_clear"):
        assert kind in kinds, kinds
    assert [e["t_s"] for e in events] == sorted(e["t_s"] for e in events)
    start = next(e for e in events if e["event"] == "fault_start")
    assert start["t_s"] == 1.0 and start["match"] == "leader->f1" and "partition=on" in start["set"]
    fset = next(e for e in events if e["event"] == "fault_set")
    fclear = next(e for e in events if e["event"] == "fault_clear")
    assert 2.0 < fset["t_s"] < fclear["t_s"] < DURATION_S
    assert fset["links"] == ["leader->f1"] and "loss=bernoulli:1" in fset["message"]

    metrics = json.loads((out / "metrics.json").read_text())
    link = metrics["links"]["leader->f1"]
    assert 7 <= link["dropped_partition"] <= 12  # one second of a 10 Hz sender
    assert link["dropped_loss"] > 0
    assert link["sent"] == link["delivered"] - link["duplicated"] + link["dropped"]
    assert link["delay_s"]["max"] <= 0.3 + 1e-9
    assert metrics["runtime"]["emulator"]["fault_commands"] == {"applied": 2, "refused": 0}
