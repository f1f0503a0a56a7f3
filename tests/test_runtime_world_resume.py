"""`synform up --chaos configs/chaos/world.toml`: the world killed (SIGKILL) at 6 s of a
30 s run of configs/chaos_trio.toml and restarted 1 s later resumes the run from its
checkpoint in the run folder instead of starting a new one:

* the same run: one ``run_start``, one true-time line (every robot's steps and true times
  go on across the outage as its own clock counted them), a complete sample grid;
* nothing of the record before the checkpoint lost: every tick row sealed by then kept
  its report; no tick row inside the outage (the world was not there to see one);
* the outage recorded: ``runtime.world.resumes``, a ``world_resumed`` event, the fault's
  ``chaos`` entry, the formation settled again.

Recovery bound (the formation back under the 0.2 m threshold for ``hold_s``, from the
kill): every robot stops while the world is down (the world brakes them all from its
checkpoint on, their agents brake blind), so no robot has a leader to catch up with; what
remains is the outage (measured: kill to the world's token back), the syn-point wait of
both followers in case their alignment broke (``instants_for(1e-4 / 2, K = 3)`` = 74
instants each, union bound: both within 7.4 s with probability ≥ 1 − 1e-4,
tests/syn_bounds.py), SETTLE_S for the transient (the scenario settles from start poses
2.2 m off in 3.2 s in ``synform sim chaos_trio``; twice that plus a second) and ``hold_s``.
A recovery later than the run's end cannot be seen: the bound is asserted when it ends
within the run.

A world stopped (SIGTERM) mid-run and started again on its run folder resumes it too, and
a checkpoint that cannot be resumed stops the world with a one-line error (exit 2).
"""

from __future__ import annotations

import csv
import itertools
import json
import signal
import threading
from pathlib import Path

import pytest
from runtime_procs import run_to_end, synform
from syn_bounds import instants_for

from synform import wire
from synform.messages import CommandMsg
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.chaos_plan import load_plan
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.ground_truth import SEAL_S

pytestmark = pytest.mark.realtime
LONG_RUN_S = 38  # about how long this module runs: the longest start first (conftest)

REPO = Path(__file__).resolve().parents[1]
PLAN = REPO / "configs" / "chaos" / "world.toml"
DURATION = "duration_s=30"
TRIO = load_scenario(resolve_scenario("chaos_trio"), [DURATION])
KILL = load_plan(PLAN, TRIO).fault[0]
HOLD_S = load_plan(PLAN, TRIO).hold_s
SETTLE_S = 7.5
P_FAIL = 1e-4
PERIOD = TRIO.period_s


def recovery_bound_s(f: dict) -> float:
    k = TRIO.network.delay.max_steps - TRIO.network.delay.min_steps + 1
    syn_wait_s = instants_for(P_FAIL / 2, k) * PERIOD
    return f["end_s"] - f["t_s"] + syn_wait_s + SETTLE_S + HOLD_S


@pytest.fixture(scope="module")
def resumed_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("resume")
    rc, err, leftovers = run_to_end(
        synform("up", "chaos_trio", "--set", DURATION, "--chaos", str(PLAN),
                "--listen", free_endpoint(), "--out", str(tmp / "run"), "--quiet")
    )  # fmt: skip
    run = tmp / "run"
    return rc, err, json.loads((run / "metrics.json").read_text()), run, leftovers


def _ticks(run: Path, rid: str) -> list[dict]:
    with (run / "ticks" / f"{rid}.csv").open() as fh:
        return list(csv.DictReader(fh))


def _events(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines()]


def test_the_run_completes_and_the_world_resumed_it(resumed_run) -> None:
    code, err, m, run, leftovers = resumed_run
    assert code == 0, err
    assert leftovers == []
    for log in (run / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
    assert "resumed the run at T = " in (run / "logs" / "world.log").read_text()
    assert not (run / "checkpoint.bin").exists() and not (run / "checkpoint.log").exists()
    (f,) = m["chaos"]
    assert (f["fault"], f["target"]) == ("kill", "world")
    (r,) = m["runtime"]["world"]["resumes"]
    # Dead from (at the latest) the kill until (at the earliest) its restart down_s later.
    assert r["from_s"] < f["end_s"] and r["at_s"] >= f["t_s"]
    assert r["at_s"] - r["from_s"] >= KILL.down_s
    events = _events(run)
    assert [e["t_s"] for e in events if e["event"] == "run_start"] == [0.0]  # one run
    assert [(e["t_s"], e["from_s"]) for e in events if e["event"] == "world_resumed"] == [
        (r["at_s"], r["from_s"])
    ]
    assert {e["event"] for e in events} >= {"chaos_start", "chaos_end", "run_end"}


def test_the_record_has_no_gap_but_the_outage(resumed_run) -> None:
    _, _, m, run, _ = resumed_run
    (r,) = m["runtime"]["world"]["resumes"]
    world = list(csv.DictReader((run / "world.csv").open()))
    assert [float(w["t_s"]) for w in world] == pytest.approx(
        [k * PERIOD for k in range(round(TRIO.duration_s / PERIOD) + 1)], abs=1e-9
    )  # the whole grid, the outage too (the robots braked by the world's model)
    for rid in TRIO.robots:
        ticks = _ticks(run, rid)
        t = [float(k["t_true_s"]) for k in ticks]
        before = [k for k, ti in zip(ticks, t, strict=True) if ti <= r["from_s"]]
        after = [k for k, ti in zip(ticks, t, strict=True) if ti >= r["at_s"]]
        assert len(before) + len(after) == len(ticks)  # nothing inside the outage
        assert int(before[0]["step"]) <= 1  # kept from the run's start
        # Every row sealed at the checkpoint kept its report.
        sealed = [k for k in before if float(k["t_true_s"]) < r["from_s"] - SEAL_S]
        assert sealed and all(k["action"] for k in sealed), rid
        # One true-time line: the agent's steps went on with true time across the outage.
        a, b = before[-1], after[0]
        steps = int(b["step"]) - int(a["step"])
        assert steps * PERIOD == pytest.approx(
            float(b["t_true_s"]) - float(a["t_true_s"]), abs=2 * PERIOD
        )


def test_the_formation_settles_again(resumed_run) -> None:
    _, _, m, run, _ = resumed_run
    (f,) = m["chaos"]
    bound = recovery_bound_s(f)
    if f["t_s"] + bound <= m["duration_s"]:
        assert f["recovery_s"] is not None and f["recovery_s"] <= bound, f
    assert m["all_settled"], {rid: r["final_error_m"] for rid, r in m["robots"].items()}
    # The followers controlled again on fresh leader data after the outage.
    (r,) = m["runtime"]["world"]["resumes"]
    for rid in ("f1", "f2"):
        after = [k for k in _ticks(run, rid) if float(k["t_true_s"]) >= r["at_s"]]
        assert ("control", "fresh") in [(k["action"], k["status"]) for k in after]


def test_a_checkpoint_that_cannot_be_resumed_is_refused(procs, tmp_path: Path) -> None:
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", "chaos_trio", "--listen", ep))
    bad = tmp_path / "checkpoint.bin"
    bad.write_bytes(b"synform world checkpoint 1\n" + b"\x00" * 40)
    world = procs.start(synform("world", "--connect", ep, "--checkpoint", str(bad)))
    _, err = world.communicate(timeout=120)
    assert world.returncode == 2, err
    assert f"--checkpoint: {bad}: corrupt (its digest does not match)" in " ".join(err.split())
    assert "Traceback" not in err


SOLO = """
name = "solo"
duration_s = 3.0
[robots.leader]
reference = { v_mps = 1.0, w_radps = 0.0 }
"""


def test_a_world_stopped_mid_run_resumes_it_on_its_run_folder(procs, tmp_path: Path) -> None:
    """We are the leader's agent: one command (1 m/s) at the start, then nothing. The world
    is stopped at T ≥ 1 s and started again: the run goes on to its 3 s (or, if the restart
    took longer than that, ends at once), the robot braked from the checkpoint's instant on
    (at most a_max·δ slower per period), and still."""
    path = tmp_path / "solo.toml"
    path.write_text(SOLO)
    ep, out = free_endpoint(), tmp_path / "run"
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    world_cmd = synform("world", "--connect", ep, "--out", str(out))
    world = procs.start(world_cmd)
    with Bus.client([ep], timeout_s=60.0) as bus:
        t_now = [0.0]
        started = threading.Event()

        def on_pose(key: str, payload: bytes) -> None:
            t_now[0] = wire.decode_pose(payload).t_s
            started.set()

        bus.subscribe(wire.key_pose("demo", "leader"), on_pose)
        bus.token(wire.key_alive("demo", "agent/leader"))
        assert started.wait(60.0)
        bus.publisher(wire.key_cmd("demo", "leader")).put(
            wire.encode_cmd(CommandMsg("leader", 1, 0, 1.0, 0.0))
        )
        while t_now[0] < 1.0:  # the world's own true time, from its publications
            assert world.poll() is None
            started.clear()
            assert started.wait(10.0)
        world.send_signal(signal.SIGTERM)
        _, err = world.communicate(timeout=60)
        assert world.returncode == 0, err
        assert (out / "checkpoint.bin").exists() and not (out / "metrics.json").exists()
        again = procs.start(world_cmd)
        _, err = again.communicate(timeout=60)
    assert again.returncode == 0, err
    assert "resumed the run at T = " in err
    assert not (out / "checkpoint.bin").exists()
    m = json.loads((out / "metrics.json").read_text())
    (r,) = m["runtime"]["world"]["resumes"]
    assert 1.0 <= r["from_s"] < r["at_s"]  # back after the run's end if its start was slow
    assert m["robots"]["leader"]["ticks"] == 1  # the one command, kept from before the stop
    world = list(csv.DictReader((out / "world.csv").open()))
    assert [float(w["t_s"]) for w in world] == pytest.approx([0.1 * k for k in range(31)])
    x = [float(w["leader_x"]) for w in world]
    steps = [b - a for a, b in itertools.pairwise(x)]
    k0 = int(r["from_s"] / 0.1)
    assert steps[k0 - 1] == pytest.approx(0.1)  # 1 m/s up to the checkpoint
    a_max = 5.0  # the default a_v_max_mps2
    assert all(a - b <= a_max * 0.1 * 0.1 + 1e-9 for a, b in itertools.pairwise(steps))
    assert steps[-1] == 0.0 and x[-1] < x[k0] + 0.2  # stopped within 1 m/s / a_max
