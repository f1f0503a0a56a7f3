"""``synform explore``: seeded fault schedules in virtual time (deterministic sim tests).

Runs on ``chaos_trio`` (three robots, K = 3) with every fault drawn in the first seconds
and short durations, so a run is a few seconds of simulation.
"""

from __future__ import annotations

import json
import random

from click.testing import CliRunner

from synform.cli.main import cli
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim import explore
from synform.sim.explore import RANGES, RunReport, draw_faults, explore_run, summary
from synform.sim_world.invariants import Violation

TRIO = load_scenario(resolve_scenario("chaos_trio"))
SHORT = {**RANGES, "faults": (2, 3), "at_s": (2.0, 5.0), "down_s": (0.1, 1.0),
         "flood_s": (0.2, 1.0), "pose_s": (0.1, 1.0), "link_s": (0.2, 1.0)}  # fmt: skip
BOUND_S = 30.0  # K = 3: 79 instants (7.9 s) hold a syn point at 2.5e-5; settling ~4 s


def test_a_schedule_is_drawn_from_the_seed_alone_and_within_its_ranges() -> None:
    a = draw_faults(random.Random(11), TRIO, SHORT)
    assert a == draw_faults(random.Random(11), TRIO, SHORT)
    assert a != draw_faults(random.Random(12), TRIO, SHORT)
    for f in a:
        assert 2.0 <= f["at_s"] <= 5.0 and f["kind"] in explore.KINDS


def test_runs_keep_every_invariant_and_replay_exactly() -> None:
    first = explore_run(TRIO, 3, SHORT, BOUND_S)
    assert first.violations == [], first.violations
    assert first.resettle_s is not None and first.resettle_s <= BOUND_S
    again = explore_run(TRIO, 3, SHORT, BOUND_S)
    assert (again.faults, again.simulated_s, again.resettle_s) == (
        first.faults,
        first.simulated_s,
        first.resettle_s,
    )


def test_a_violation_is_reported_with_its_seed_and_replay_command(monkeypatch, tmp_path) -> None:
    """A run made to break an invariant (a synthetic report) reaches the output and the
    JSON with the one command that replays it (overrides included), and the exit code
    is 1."""

    def broken(scn: object, seed: int) -> RunReport:
        v = Violation("command_bounds", 4.2, "f1", "command (3.0, 0.0) beyond the bounds")
        return RunReport(seed, [{"kind": "kill", "target": "f1", "at_s": 4.0, "down_s": 1.0}],
                         20.0, 0.5, 3.0, 5.0, [v] if seed == 8 else [])  # fmt: skip

    monkeypatch.setattr("synform.cli.explore_cmd.explore_run", broken)
    out = tmp_path / "explore.json"
    res = CliRunner().invoke(
        cli,
        ["explore", "chaos_trio", "--set", "settle_threshold_m=0.3", "--runs", "3", "--seed", "7",
         "--jobs", "1", "--json", str(out)],
    )  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "seed 8: command_bounds violated by f1 at 4.20 s" in res.output
    replay = "synform explore chaos_trio --set settle_threshold_m=0.3 --runs 1 --seed 8"
    assert f"replay: {replay}" in res.output
    data = json.loads(out.read_text())
    assert data["runs"] == 3 and data["seeds"] == [7, 8, 9]
    [v] = data["violations"]
    assert (v["seed"], v["invariant"], v["replay"]) == (8, "command_bounds", replay)
    assert data["simulated_s"] == 60.0 and data["wall_s"] > 0


def test_the_summary_counts_faults_by_kind() -> None:
    r = RunReport(1, [{"kind": "kill", "target": "world", "at_s": 1.0, "down_s": 1.0},
                      {"kind": "kill", "target": "f1", "at_s": 2.0, "down_s": 1.0},
                      {"kind": "flood", "at_s": 3.0, "for_s": 1.0, "rate_hz": 50.0}],
                  10.0, 1.0, 2.0, 4.0)  # fmt: skip
    s = summary("x", [r], 2.0)
    assert s["faults_drawn"] == {"flood": 1, "kill_agent": 1, "kill_world": 1}
    assert s["violations"] == [] and s["sim_per_wall"] == 5.0
