"""``sim --chaos``: every fault kind in virtual time, deterministic sim tests (fixed seeds).

One plan on ``chaos_trio`` (leader -> f1 -> f2, K = 3, settles in ~4 s) holds one fault of
each kind, 3-10 s apart; the run is made once and each test reads what its fault did.
"""

from __future__ import annotations

import itertools
import json
import math

import pytest
from click.testing import CliRunner

from synform.cli.main import cli
from synform.scenario.chaos_plan import ChaosError, check_plan, plan_from_dict
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import SimResult, simulate

DURATION_S = 62.0
TRIO = load_scenario(resolve_scenario("chaos_trio"), [f"duration_s={DURATION_S}"])
FAULTS = [
    {"kind": "clock", "target": "f1", "at_s": 6.0, "step_s": 5.0},
    {"kind": "flood", "at_s": 9.0, "for_s": 2.0, "rate_hz": 200.0},
    {"kind": "pose", "target": "f2", "at_s": 16.0, "for_s": 1.0},
    {"kind": "kill", "target": "f1", "at_s": 24.0, "down_s": 1.0},
    {"kind": "kill", "target": "leader", "at_s": 34.0, "down_s": 1.0},
    {"kind": "kill", "target": "emulator", "at_s": 44.0, "down_s": 1.0},
    {"kind": "kill", "target": "world", "at_s": 52.0, "down_s": 1.0},
]
PLAN = check_plan(plan_from_dict({"seed": 1, "hold_s": 3.0, "fault": FAULTS}), TRIO, shell="sim")


@pytest.fixture(scope="module")
def run() -> SimResult:
    return simulate(TRIO, plan=PLAN)


def _entry(res: SimResult, index: int) -> dict:
    return next(c for c in res.metrics["chaos"] if c["index"] == index)


def _rows(res: SimResult, rid: str, t0: float, t1: float) -> list:
    return [r for r in res.ticks[rid] if t0 <= r.t_true_s < t1]


@pytest.mark.parametrize("index", range(len(FAULTS)))
def test_the_formation_recovers_from_every_fault_kind(run: SimResult, index: int) -> None:
    """Each fault is an entry of the metrics' ``chaos`` list, and the formation recovers
    (under the threshold from then on for ``hold_s``) before the next fault starts."""
    e = _entry(run, index)
    f = FAULTS[index]
    assert (e["fault"], e["t_s"]) == (f["kind"], f["at_s"])
    nxt = FAULTS[index + 1]["at_s"] if index + 1 < len(FAULTS) else DURATION_S
    assert e["recovered_at_s"] is not None and e["recovered_at_s"] < nxt, e


def test_a_killed_agent_restarts_with_a_new_epoch(run: SimResult) -> None:
    """f1 ticks no more while dead, its robot is braked by the watchdog, it comes back with
    a new epoch: f2 counts the epoch change; the leader's kill makes f1 count one too."""
    assert not _rows(run, "f1", 24.0, 25.0)
    assert run.counters["f2"]["epoch_change"] == 1
    assert run.counters["f1"]["epoch_change"] == 1  # f1's new incarnation saw the leader's
    lost = [e for e in run.events if e["event"] == "robot_lost" and e["robot"] == "f1"]
    assert lost[0]["t_s"] == 24.0
    x = [p[0] for p in run.samples.poses["f1"]]
    k = round(24.9 / TRIO.period_s)
    assert x[k] == x[k - 1]  # at rest: the watchdog braked it (0.5 m/s, 5 m/s² bounds)


def test_an_emulator_restart_drops_every_link_and_every_pose(run: SimResult) -> None:
    """While the emulator is down no robot gets a pose (no tick row) and the world's
    watchdog brakes every robot (every token is gone); they are back once it is."""
    k = round(44.9 / TRIO.period_s)
    for rid in TRIO.robots:
        assert not _rows(run, rid, 44.0, 45.0), rid
        assert _rows(run, rid, 45.0, 46.0), rid
        assert run.samples.poses[rid][k] == run.samples.poses[rid][k - 1], rid
    lost = {e["robot"] for e in run.events if e["event"] == "robot_lost" and e["t_s"] == 44.0}
    assert lost == set(TRIO.robots)


def test_a_world_restart_resumes_its_state(run: SimResult) -> None:
    """No poses and no commands while the world is down; its robots are braked meanwhile
    and the run resumes where they are (no jump back to the scenario's poses)."""
    for rid in TRIO.robots:
        assert not _rows(run, rid, 52.0, 53.0), rid
        before = [r for r in run.ticks[rid] if r.t_true_s < 52.0][-1]
        after = _rows(run, rid, 53.0, 54.0)[0]
        assert math.hypot(after.x - before.x, after.y - before.y) < 0.5, rid


def test_a_pose_outage_holds_then_brakes_blind(run: SimResult) -> None:
    """f2 without poses for 1 s: 3 instants hold (the held command sent again), then the
    safe stop."""
    before = _rows(run, "f2", 15.8, 16.0)[-1]
    rows = _rows(run, "f2", 16.0, 17.0)
    assert [r.action for r in rows] == ["no_pose"] * 10
    assert [(r.v_cmd, r.w_cmd) for r in rows[:3]] == [(before.v_cmd, before.w_cmd)] * 3
    assert [abs(r.v_cmd) for r in rows][-1] == 0.0


def test_a_clock_fault_steps_the_agent_s_wall_clock(run: SimResult) -> None:
    rows = run.ticks["f1"]
    # the wall clock's advance beyond true time's, between consecutive ticks
    jumps = [
        (b.t_true_s, (b.t_local_s - a.t_local_s) - (b.t_true_s - a.t_true_s))
        for a, b in itertools.pairwise(rows)
    ]
    big = [(t, j) for t, j in jumps if j > 1.0]
    assert len(big) == 1 and 6.0 < big[0][0] < 6.3 and big[0][1] == pytest.approx(5.0, abs=0.01)


def test_a_flood_is_refused_by_every_decoder_and_counted(run: SimResult) -> None:
    """400 payloads round-robin over every key: followers count decode errors on their
    ``rx`` (including ``tx`` garbage relayed to them), malformed poses and clock faults;
    the world counts its own; no decoder took one."""
    assert run.garbage_accepted == 0
    world = run.metrics["runtime"]["world"]["drops"]
    assert world["cmd_malformed"] > 0 and world["telemetry_malformed"] > 0
    c = run.counters["f2"]  # f1 restarted since: its counters started over
    assert c["decode_errors"] > 0 and c["pose_malformed"] > 0 and c["clock_fault_malformed"] > 0


def test_the_same_seed_gives_the_same_metrics_and_another_differs() -> None:
    scn = load_scenario(resolve_scenario("chaos_trio"), ["duration_s=14"])
    faults = [{**f, "at_s": f["at_s"] / 4} for f in FAULTS]
    plan = check_plan(plan_from_dict({"seed": 1, "fault": faults}), scn, shell="sim")

    def metrics(seed: int) -> dict:
        m = simulate(scn, seed=seed, plan=plan).metrics
        for r in m["robots"].values():
            for k in [k for k in r if k.startswith("solve_ms")]:
                del r[k]
        return m

    a = metrics(4)
    assert a == metrics(4)
    assert a != metrics(5)


def test_up_refuses_a_fault_only_sim_can_inject() -> None:
    with pytest.raises(ChaosError, match="fault.2.kind: 'pose' faults run only in synform sim"):
        check_plan(PLAN, TRIO)


def test_the_sim_command_takes_a_plan_and_names_a_bad_field(tmp_path) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text('[[fault]]\nkind = "pose"\ntarget = "f1"\nat_s = 2.0\nfor_s = 0.5\n')
    out = tmp_path / "m.json"
    args = ["sim", "chaos_trio", "--duration", "6", "--quiet", "--json", str(out)]
    res = CliRunner().invoke(cli, [*args, "--chaos", str(plan)])
    assert res.exit_code == 0, res.output
    [entry] = json.loads(out.read_text())["chaos"]
    assert (entry["fault"], entry["target"], entry["end_s"]) == ("pose", "f1", 2.5)
    plan.write_text('[[fault]]\nkind = "kill"\ntarget = "f9"\nat_s = 2.0\n')
    res = CliRunner().invoke(cli, [*args, "--chaos", str(plan)])
    assert res.exit_code == 2 and "--chaos: fault.0.target: 'f9' is not a robot" in res.output
