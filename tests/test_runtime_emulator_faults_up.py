"""Faults in a live `synform up` run: a fault set and cleared during the run and the
scenario's fault window all reach the run folder's events.jsonl, and metrics.json carries
the emulator's per-link stats under "links", as the sim shell's does.

The commands go over the test's own session, as the request `synform fault` sends
(``emulator/faults``, whose command line tool has its own tests beside one emulator:
test_runtime_emulator_faults.py); so each takes a round trip, not an interpreter's start,
and the run need only outlast the waits. The test waits for conditions, not for times: for
the run's true time (the world's pose replies) to pass the window, for the emulator to
count a loss drop, each with a deadline far above what it takes (WAIT_S)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from runtime_procs import WAIT_S, Lines, synform, wait_until

from synform import wire
from synform.runtime.emulator_router import ask_faults
from synform.runtime.transport import Bus, free_endpoint

LONG_RUN_S = 15  # about how long this module runs: the longest start first (conftest)

TRIP_SLACK_S = 0.1  # how far trips may differ: a period, well above any seen
DURATION_S = 10.0  # the window ends at 2 s; the set, the drop and the clear take ms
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


def _true_s(bus: Bus) -> float:
    replies = bus.get(wire.key_pose("demo", "leader"), 1.0)
    return max((wire.decode_pose(p).t_s for _, p in replies), default=-1.0)


def _loss_drops(bus: Bus) -> int:
    replies = bus.get(wire.key_emulator_stats("demo"), 1.0)
    stats = [wire.decode_emulator_stats(p)["links"]["leader->f1"] for _, p in replies]
    return max((s.get("dropped_loss", 0) for s in stats), default=0)


def _partitioned_bounds(out: Path, sender: str, window: tuple[float, float]) -> tuple[int, int]:
    """How many of ``sender``'s messages a partition over ``window`` (the emulator's time)
    drops, at least and at most, from the run's own record of when it sent them rather
    than from a rate: a stalled sender sends fewer. A message leaves with the command of
    its instant, which the world recorded at its true time ``t_true_s``; the emulator
    receives it at about that time on its own clock (zero at the world's first pose), off
    by differences of loopback trips (ms; the suite's load has made them tens of ms). So
    each instant within TRIP_SLACK_S of the window counts, and each one nearer its edges
    may or may not."""
    with (out / "ticks" / f"{sender}.csv").open() as f:
        sent_s = [float(row["t_true_s"]) for row in csv.DictReader(f)]
    start, end = window
    inside = sum(start + TRIP_SLACK_S <= t < end - TRIP_SLACK_S for t in sent_s)
    near = sum(start - TRIP_SLACK_S <= t < end + TRIP_SLACK_S for t in sent_s)
    return inside, near


def _fault(bus: Bus, *words: str) -> dict:
    """One fault command, as `synform fault` sends it; the emulator's reply."""
    replies = ask_faults(bus, "demo", list(words), WAIT_S)
    assert len(replies) == 1, replies  # one emulator
    return replies[0]


def test_fault_changes_and_windows_reach_the_run_folder(procs, tmp_path: Path) -> None:
    path = tmp_path / "faults_up.toml"
    path.write_text(SCENARIO)
    ep, out = free_endpoint(), tmp_path / "run"
    up = procs.start(synform("up", str(path), "--listen", ep, "--out", str(out), "--quiet"))
    err = Lines(up.stderr)
    err.wait_for("all processes up", timeout_s=90)
    with Bus.client([ep], timeout_s=WAIT_S) as bus:
        wait_until(lambda: _true_s(bus) >= 2.5, "true time past the window")
        reply = _fault(bus, "set", "leader->f1", "loss=1")
        assert reply["ok"], reply
        wait_until(lambda: _loss_drops(bus) > 0, "loss drop")
        reply = _fault(bus, "clear")
        assert reply["ok"], reply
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
    lo, hi = _partitioned_bounds(out, "leader", (1.0, 2.0))
    assert lo <= link["dropped_partition"] <= hi, (lo, hi)
    assert lo > 0  # the window held messages (8 for a 10 Hz sender that kept its period)
    assert link["dropped_loss"] > 0
    assert link["sent"] == link["delivered"] - link["duplicated"] + link["dropped"]
    assert link["delay_s"]["max"] <= 0.3 + 1e-9
    assert metrics["runtime"]["emulator"]["fault_commands"] == {"applied": 2, "refused": 0}
