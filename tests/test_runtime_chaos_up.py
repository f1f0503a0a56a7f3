"""`synform up --chaos`: one run of configs/chaos_trio.toml (leader -> f1 -> f2, 116 s) with
configs/chaos/trio.toml, one fault of each kind, each asserted separately:

* step a clock (f1 +5 s; f2 -5 s and +100 ppm): the loop keeps its oscillator's period;
* 6 s of garbage on every key: counted drops everywhere, the formation holds;
* kill + restart a follower (f1, down 2.5 s), and the leader (down 2.5 s): new epochs,
  recognised downstream (``epoch_change``), the robot after it brakes on stale data (the
  outage outlasts the 1.5 s its last prediction reaches), the formation recovers;
* restart the emulator (the router, down 1 s): every client reconnects, nothing crashes.

Recovery (every follower's formation error back under the 0.2 m settle threshold for
``hold_s`` = 3 s, from the fault's injection) after a kill is a random quantity: the
re-synchronizing followers wait for Alg. 3 syn points. Its bound (``kill_bound_s``) is
the sum of
* the measured outage (injection to the process's liveliness token back);
* the syn-point wait: with K = 3 delay values, ``instants_for(1e-4 / 2, 3)`` = 74
  instants (7.4 s) hold a syn point for each of the two followers with probability
  ≥ 1 − 0.5e-4 (tests/syn_bounds.py, exact for i.i.d. whole-period delays), so both
  with ≥ 1 − 1e-4 (union bound);
* the catch-up: a robot stopped (watchdog, then braking on stale data) for outage + wait
  lags its slot by at most v_ref·(outage + wait), closed at v_max − v_ref;
* SETTLE_S for the transient once in reach (the scenario settles from start poses 2.2 m
  off in 3.2 s in `synform sim chaos_trio`; twice that, plus a second of slack);
* the plan's ``hold_s``.
With a 3.5 s outage (2.5 s down, then the restart) that is 25 s; the plan spaces its kills
30 s apart so that recoveries normally do not overlap. Where load slows a restart so much
that they do, the later fault's disruption is counted from the earlier one's injection
(``_disrupted_from_s``).
Measured: see docs/reliability.md. A clock fault or the flood needs no re-synchronization:
recovery within the fault's own length plus SETTLE_S plus ``hold_s`` (the flood costs CPU:
pose queries time out and agents brake blind for a few instants).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from runtime_procs import run_to_end, run_verdict, synform
from syn_bounds import instants_for

from synform.runtime.transport import free_endpoint
from synform.scenario.chaos_plan import load_plan
from synform.scenario.loading import load_scenario, resolve_scenario

pytestmark = pytest.mark.realtime
LONG_RUN_S = 120  # about how long this module runs: the longest start first (conftest)

REPO = Path(__file__).resolve().parents[1]
PLAN = REPO / "configs" / "chaos" / "trio.toml"
TRIO = load_scenario(resolve_scenario("chaos_trio"))
HOLD_S = load_plan(PLAN, TRIO).hold_s
SETTLE_S = 7.5
P_FAIL = 1e-4


def _syn_wait_s(resyncing: int) -> float:
    """Every one of ``resyncing`` followers finds a syn point within this, w.p. ≥ 1 − P_FAIL."""
    k = TRIO.network.delay.max_steps - TRIO.network.delay.min_steps + 1
    return instants_for(P_FAIL / resyncing, k) * TRIO.period_s


def _disrupted_from_s(chaos: list[dict], f: dict) -> float:
    """When the disruption ``f`` recovers from began: its injection, or, if the formation
    had not recovered from the fault before it yet (a restart slowed by load), that one's."""
    i = chaos.index(f)
    while i > 0 and not chaos[i]["settled_before"]:
        i -= 1
    return chaos[i]["t_s"]


def kill_bound_s(chaos: list[dict], f: dict) -> float:
    """The recovery bound of a kill, from its injection (module docstring): the robots
    may have been stopped from the start of the disruption to the end of the syn wait."""
    t0 = _disrupted_from_s(chaos, f)
    stopped = f["end_s"] - t0 + _syn_wait_s(2)
    v_ref = TRIO.robots["leader"].reference.v_mps
    catch_up = v_ref * stopped / (TRIO.controller.v_max_mps - v_ref)
    return t0 - f["t_s"] + stopped + catch_up + SETTLE_S + HOLD_S


def calm_bound_s(f: dict) -> float:
    return f["end_s"] - f["t_s"] + SETTLE_S + HOLD_S


@pytest.fixture(scope="module")
def chaos_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("chaos")
    rc, err, leftovers = run_to_end(
        synform("up", "chaos_trio", "--chaos", str(PLAN),
                "--listen", free_endpoint(), "--json", str(tmp / "m.json"),
                "--out", str(tmp / "run"), "--quiet")
    )  # fmt: skip
    return rc, err, json.loads((tmp / "m.json").read_text()), tmp / "run", leftovers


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
        ("clock", "f1"), ("clock", "f2"), ("flood", "*"),
        ("kill", "f1"), ("kill", "leader"), ("kill", "emulator"),
    ]  # fmt: skip


def test_the_run_ends_with_every_process_stopping_cleanly(chaos_run) -> None:
    code, err, m, _, _ = chaos_run
    assert code == 0 and "warning" not in err, err
    stopped = m["teardown"]["processes"]  # the restarted ones as they were at the end
    assert set(stopped) == {"leader", "f1", "f2", "emulator"}
    unclean = {n: p for n, p in stopped.items() if p["returncode"] != 0 or p["sigkilled"]}
    assert unclean == {}, unclean


@pytest.mark.parametrize("target", ["f1", "leader"])
def test_a_killed_agent_restarts_with_a_new_epoch_and_the_formation_recovers(
    chaos_run, target: str
) -> None:
    _, _, m, run, _ = chaos_run
    f = _fault(m, "kill", target)
    assert f["recovery_s"] is not None, f
    assert f["recovery_s"] <= kill_bound_s(m["chaos"], f), (f, run_verdict(m))
    follower = "f2" if target == "f1" else "f1"
    assert m["robots"][follower]["counters"]["epoch_change"] >= 1
    # Safe stop, end to end: while its leader is gone the follower brakes on stale data,
    # and controls again once the new epoch's messages arrive.
    ticks = [
        t for t in _ticks(run, follower) if f["t_s"] <= float(t["t_true_s"]) <= f["recovered_at_s"]
    ]
    actions = [(t["action"], t["status"]) for t in ticks]
    first_brake = actions.index(("brake", "stale"))
    assert ("control", "fresh") in actions[first_brake:]


def test_a_restarted_emulator_is_rejoined_by_every_client(chaos_run) -> None:
    _, _, m, _, _ = chaos_run
    f = _fault(m, "kill", "emulator")
    assert f["recovery_s"] is not None and f["recovery_s"] <= kill_bound_s(m["chaos"], f), (
        f,
        run_verdict(m),
    )
    # After the restart every link delivers again (counters of the new emulator).
    links = m["links"]
    assert links and all(c.get("delivered", 0) > 0 for c in links.values()), links


def _due_local_s(tick: dict) -> float:
    """The instant's own-clock stamp less its wake-up lateness: when it was due. Lateness is
    reported on the host's monotonic clock; on the robot's clock it is longer by the drift
    (≤ 135 ppm here: under 1 ms for a lateness under 7 s)."""
    return float(tick["t_local_s"]) - 1e-3 * float(tick["jitter_ms"])


def test_a_clock_step_keeps_the_loop_on_its_oscillator(chaos_run) -> None:
    _, _, m, run, _ = chaos_run
    period_s = TRIO.period_s
    for rid, step_s in (("f1", 5.0), ("f2", -5.0)):
        f = _fault(m, "clock", rid)
        assert f["recovery_s"] is not None and f["recovery_s"] <= calm_bound_s(f), (
            f,
            run_verdict(m),
        )
        ticks = [t for t in _ticks(run, rid) if t["jitter_ms"]]  # its report arrived
        at = next(i for i, t in enumerate(ticks) if float(t["t_true_s"]) >= f["t_s"])
        before, after = ticks[at - 20 : at - 1], ticks[at + 2 : at + 40]
        # The loop is paced by the oscillator (instant k at mono0 + k·δ) and the wall clock
        # is the oscillator plus an offset, so every due stamp is that offset plus k·δ: a
        # drift change moves none, a step moves all after it by the step, exactly (to 1 ms:
        # float rounding and the lateness's drift). A loop on the stepped wall clock would
        # have skipped or bunched 50 instants, shifting k·δ by the step instead.
        offsets = [
            [_due_local_s(t) - period_s * int(t["step"]) for t in part] for part in (before, after)
        ]
        assert offsets[0] == pytest.approx([offsets[0][0]] * len(before), abs=1e-3)
        assert offsets[1] == pytest.approx([offsets[0][0] + step_s] * len(after), abs=1e-3)
        assert all(float(t["jitter_ms"]) > -1e-6 for t in before + after)  # never early


def test_a_garbage_flood_is_counted_and_the_formation_holds(chaos_run) -> None:
    _, _, m, _, _ = chaos_run
    f = _fault(m, "flood", "*")
    assert f["recovery_s"] is not None and f["recovery_s"] <= calm_bound_s(f), (f, run_verdict(m))
    drops = m["runtime"]["world"]["drops"]
    for reason in ("cmd_malformed", "telemetry_malformed", "chaos_event_malformed"):
        assert drops.get(reason, 0) > 0, drops
    # Counters are the last report's: a robot restarted after the flood counts from 0 again.
    restarted = {g["target"] for g in m["chaos"] if g["fault"] == "kill" and g["t_s"] > f["t_s"]}
    followers = [rid for rid in ("f1", "f2") if rid not in restarted]
    assert followers
    for rid in followers:
        c = m["robots"][rid]["counters"]
        assert c["decode_errors"] > 0 and c["clock_fault_malformed"] > 0, c
