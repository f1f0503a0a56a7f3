"""`synform up --chaos`: one run of configs/chaos_trio.toml (leader -> f1 -> f2, 85 s) with
configs/chaos/trio.toml, one fault of each kind, each asserted separately:

* kill + restart a follower (f1, down 1 s), and the leader (down 1 s): new epochs,
  recognised downstream (``epoch_change``), the formation recovers;
* restart the emulator (the router, down 1 s): every client reconnects, nothing crashes;
* step a clock (f1 +5 s; f2 -5 s and +100 ppm): the loop keeps its period, no recovery needed;
* 10 s of garbage on every key: counted drops everywhere, the formation holds.

Stated bounds (recovery = every follower's formation error back under the 0.2 m settle
threshold for 3 s, measured from the fault's injection): a kill or router restart within
RECOVERY_KILL_S, a clock fault or flood within RECOVERY_CALM_S. Measured on this 2-core
machine (shared, loaded): f1 kill 13-21 s (f2 must re-synchronize to f1's new epoch
behind it), leader kill 9-13 s, emulator 7-9 s, clock faults 0.1-3 s, flood 0.1-5 s (the
flood costs CPU: pose queries time out and agents brake blind for a few instants).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from runtime_procs import synform

from synform.runtime.transport import free_endpoint

REPO = Path(__file__).resolve().parents[1]
RECOVERY_KILL_S = 25.0
RECOVERY_CALM_S = 10.0


@pytest.fixture(scope="module")
def chaos_run(tmp_path_factory):
    from runtime_procs import Procs

    p = Procs()
    tmp = tmp_path_factory.mktemp("chaos")
    up = p.start(
        synform("up", "chaos_trio", "--chaos", str(REPO / "configs" / "chaos" / "trio.toml"),
                "--listen", free_endpoint(), "--json", str(tmp / "m.json"),
                "--out", str(tmp / "run"), "--quiet")
    )  # fmt: skip
    try:
        _, err = up.communicate(timeout=300)
        leftovers = p.leftovers()
    finally:
        p.cleanup()
    yield up.returncode, err, json.loads((tmp / "m.json").read_text()), tmp / "run", leftovers


def _fault(m: dict, kind: str, target: str) -> dict:
    (f,) = [f for f in m["chaos"] if f["fault"] == kind and f["target"] == target]
    return f


def _ticks(run: Path, rid: str) -> list[dict]:
    with (run / "ticks" / f"{rid}.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_no_process_crashed_and_every_fault_is_recorded(chaos_run) -> None:
    code, err, m, run, leftovers = chaos_run
    assert code == 0, err
    assert leftovers == []
    for log in (run / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
    assert [(f["fault"], f["target"]) for f in m["chaos"]] == [
        ("kill", "f1"), ("kill", "leader"), ("kill", "emulator"),
        ("clock", "f1"), ("clock", "f2"), ("flood", "*"),
    ]  # fmt: skip


@pytest.mark.parametrize("target", ["f1", "leader"])
def test_a_killed_agent_restarts_with_a_new_epoch_and_the_formation_recovers(
    chaos_run, target: str
) -> None:
    _, _, m, run, _ = chaos_run
    f = _fault(m, "kill", target)
    assert f["settled_before"] and f["recovery_s"] is not None, f
    assert f["recovery_s"] <= RECOVERY_KILL_S, f
    follower = "f2" if target == "f1" else "f1"
    assert m["robots"][follower]["counters"]["epoch_change"] >= 1
    # Safe stop, end to end: while its leader is gone the follower brakes on stale data,
    # and controls again once the new epoch's messages arrive.
    ticks = [t for t in _ticks(run, follower) if f["t_s"] <= float(t["t_true_s"])]
    actions = [(t["action"], t["status"]) for t in ticks[:100]]
    first_brake = actions.index(("brake", "stale"))
    assert ("control", "fresh") in actions[first_brake:]


def test_a_restarted_emulator_is_rejoined_by_every_client(chaos_run) -> None:
    _, _, m, _, _ = chaos_run
    f = _fault(m, "kill", "emulator")
    assert f["recovery_s"] is not None and f["recovery_s"] <= RECOVERY_KILL_S, f
    # After the restart every link delivers again (counters of the new emulator).
    links = m["links"]
    assert links and all(c.get("delivered", 0) > 0 for c in links.values()), links


def test_a_clock_step_keeps_the_loop_on_its_oscillator(chaos_run) -> None:
    _, _, m, run, _ = chaos_run
    for rid, step_s in (("f1", 5.0), ("f2", -5.0)):
        f = _fault(m, "clock", rid)
        assert f["recovery_s"] is not None and f["recovery_s"] <= RECOVERY_CALM_S, f
        ticks = _ticks(run, rid)
        at = next(i for i, t in enumerate(ticks) if float(t["t_true_s"]) >= f["t_s"])
        before, after = ticks[at - 5 : at], ticks[at + 2 : at + 40]
        jump = float(after[0]["t_local_s"]) - float(before[-1]["t_local_s"])
        assert jump == pytest.approx(
            step_s + 0.1 * (int(after[0]["step"]) - int(before[-1]["step"])), abs=0.05
        )
        # Still one instant per period of true time (a loop on the stepped wall clock
        # would have lost or bunched 50 instants).
        span_s = float(after[-1]["t_true_s"]) - float(after[0]["t_true_s"])
        steps = int(after[-1]["step"]) - int(after[0]["step"])
        assert steps * 0.1 == pytest.approx(span_s, abs=0.3)


def test_a_garbage_flood_is_counted_and_the_formation_holds(chaos_run) -> None:
    _, _, m, _, _ = chaos_run
    f = _fault(m, "flood", "*")
    assert f["recovery_s"] is not None and f["recovery_s"] <= RECOVERY_CALM_S, f
    drops = m["runtime"]["world"]["drops"]
    for reason in ("cmd_malformed", "telemetry_malformed", "chaos_event_malformed"):
        assert drops.get(reason, 0) > 0, drops
    for rid in ("f1", "f2"):
        c = m["robots"][rid]["counters"]
        assert c["decode_errors"] > 0 and c["clock_fault_malformed"] > 0, c
