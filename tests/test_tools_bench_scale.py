"""`synform bench scale` runs a tiny generated formation through `synform up` and writes
valid JSON; the generated formation is a balanced tree whose slots never collide."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from synform.scenario.loading import scenario_from_dict
from synform.tools.bench import scale as bench_scale
from synform.tools.bench.scale import summarize_run
from synform.tools.formation_gen import slots, to_toml, tree_scenario

LONG_RUN_S = 10  # about how long this module runs: the longest start first (conftest)


@pytest.mark.parametrize(("n", "branching"), [(1, 2), (7, 2), (40, 3), (100, 2)])
def test_generated_tree_is_balanced_and_its_slots_do_not_collide(n: int, branching: int) -> None:
    raw = tree_scenario(n, branching, spacing_m=2.0)
    scn = scenario_from_dict(tomllib.loads(to_toml(raw)))  # valid, and TOML round-trips
    assert scenario_from_dict(raw) == scn and len(scn.robots) == n
    depth = max(len(scn.chain(r)) for r in scn.robots)
    assert depth == math.ceil(math.log(n * (branching - 1) + 1, branching)) - 1
    followers: dict[str, int] = {}
    for r in scn.robots.values():
        if r.leader is not None:
            followers[r.leader] = followers.get(r.leader, 0) + 1
    assert max(followers.values(), default=0) <= branching
    xy = slots(n, branching, 2.0)
    assert (
        min((math.dist(a, b) for i, a in enumerate(xy) for b in xy[i + 1 :]), default=2.0)
        >= 2.0 - 1e-9
    )
    for rid, r in scn.robots.items():  # eq. 5 from the leader's slot gives the robot's own
        if r.leader is None:
            continue
        lp, p = scn.robots[r.leader].pose, r.pose
        assert lp.x_m - r.rho_m * math.cos(r.phi_rad) == pytest.approx(p.x_m, abs=1e-9), rid
        assert lp.y_m - r.rho_m * math.sin(r.phi_rad) == pytest.approx(p.y_m, abs=1e-9), rid


def test_same_arguments_same_scenario() -> None:
    assert to_toml(tree_scenario(30, seed=3)) == to_toml(tree_scenario(30, seed=3))
    assert to_toml(tree_scenario(30, seed=3)) != to_toml(tree_scenario(30, seed=4))


def test_bench_scale_writes_json(procs, tmp_path: Path) -> None:
    out = tmp_path / "scale.json"
    p = procs.start(
        [
            sys.executable,
            "-m",
            "synform",
            "bench",
            "scale",
            "--agents",
            "3",
            "--duration",
            "4",
            "--json",
            str(out),
        ]
    )
    _, stderr = p.communicate(timeout=180)
    assert p.returncode == 0, stderr
    assert procs.leftovers() == []
    got = json.loads(out.read_text())
    assert got["agents"] == 3 and got["agents_reporting"] == 3
    assert got["up_exit_code"] == 0 and got["up_stderr_tail"] == []
    assert 0.0 <= got["pose_query_rate"] <= 1.0
    assert 0.0 <= got["deadline_miss_rate"] <= 1.0
    assert isinstance(got["formation_held"], bool) and got["jitter_ms_p99"] is not None
    usage = got["usage"]
    assert usage["agent_rss_mb"]["max"] > 0 and got["emulator_msgs_per_s"] > 0
    assert set(usage["agents_each"]) == {"leader", "f1", "f2"}
    tick = usage["agent_tick_cpu_ms"]  # an agent's CPU per 100 ms period, from its % of a core
    assert tick["median"] == pytest.approx(
        float(np.median([a["cpu_pct"] for a in usage["agents_each"].values()]))
    )
    assert usage["world_cpu_pct_per_robot"] == pytest.approx(usage["world"]["cpu_pct"] / 3)
    stops = got["stop_s"]  # SIGTERM to exit per role; the world ended the run by itself
    assert set(stops) == {"agent", "emulator"} and stops["agent"]["n"] == 3
    assert 0 < stops["agent"]["p50_s"] <= stops["agent"]["max_s"]
    assert stops["agent"]["sigkilled"] == [] and stops["emulator"]["sigkilled"] == []


def test_bench_scale_rejects_a_bad_size() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "synform", "bench", "scale", "--agents", "0"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 2 and "--agents" in res.stderr


def test_a_robot_that_never_reported_is_named_not_a_crash() -> None:
    loop = {
        "deadline_misses": 2, "skipped_ticks": 0, "loop_jitter_ms": {"p99": 1.5},
        "tick_ms": {"p99": 3.0}, "pose_rtt_ms": {"p99": None},
    }  # fmt: skip
    robot = {"ticks": 100, "leader": None, "counters": {}}
    robot |= {"steady_rms_m": None, "final_error_m": None}
    metrics = {
        "robots": {"leader": robot, "f1": {**robot, "ticks": 0, "leader": "leader"}},
        "runtime": {"leader": loop, "f1": {"silent_spells": 1}, "world": {"cpu_pct": 3.0}},
        "links": {}, "duration_s": 10.0, "period_s": 0.1, "all_settled": False,
        "formation_settle_time_s": None, "settle_threshold_m": 0.1, "teardown": {"roles": {}},
    }  # fmt: skip
    got = summarize_run(metrics, 2)
    assert got["agents_reporting"] == 1 and got["agents_silent"] == ["f1"]
    assert got["deadline_misses"] == 2 and got["deadline_miss_rate"] == 0.02
    assert got["formation_held"] is False


def test_a_fleet_whose_agents_were_silent_has_not_held_even_if_every_robot_settled() -> None:
    """Robots that never moved sit in their start slots: the world counts them settled. So
    held needs every agent reporting and the links carrying their states."""
    robot = {"ticks": 0, "leader": "leader", "counters": {}, "steady_rms_m": 0.0}
    robot |= {"final_error_m": 0.0}
    metrics = {
        "robots": {"leader": {**robot, "leader": None}, "f1": robot},
        "runtime": {"leader": {}, "f1": {}, "world": {"cpu_pct": 3.0}},
        "links": {}, "duration_s": 10.0, "period_s": 0.1, "all_settled": True,
        "formation_settle_time_s": 0.0, "settle_threshold_m": 0.2, "teardown": {"roles": {}},
    }  # fmt: skip
    got = summarize_run(metrics, 2)
    assert got["agents_reporting"] == 0 and got["formation_held"] is False
    reporting = {"deadline_misses": 0, "skipped_ticks": 0, "loop_jitter_ms": {"p99": 1.0}}
    reporting |= {"tick_ms": {"p99": 1.0}, "pose_rtt_ms": {"p99": None}}
    metrics["runtime"] |= {"leader": reporting, "f1": reporting}
    assert summarize_run(metrics, 2)["formation_held"] is False  # its link carried nothing
    metrics["links"] = {"leader->f1": {"delivered": 100}}  # one state per period: all of them
    assert summarize_run(metrics, 2)["formation_held"] is True
    metrics["links"] = {"leader->f1": {"delivered": 89}}  # a fleet still starting, say
    assert summarize_run(metrics, 2)["formation_held"] is False


def test_repeated_runs_count_what_held_and_keep_the_worst(monkeypatch) -> None:
    """``--runs``: every run kept; held counted; the worst rates and the fewest links."""
    results = iter([
        {"formation_held": True, "deadline_miss_rate": 0.0, "pose_timeout_rate": 0.01,
         "link_delivery_rate": 0.99, "usage": {"agent_tick_cpu_ms": {"median": 1.4}},
         "valid": True, "verdict": "held, valid"},
        {"formation_held": False, "deadline_miss_rate": 0.02, "pose_timeout_rate": None,
         "link_delivery_rate": 0.5, "usage": None, "valid": False, "verdict": "not held, …"},
    ])  # fmt: skip
    calls = []

    def fake_run(n_agents: int, progress, **kwargs) -> dict:
        calls.append((n_agents, kwargs))
        progress("running")
        return next(results)

    monkeypatch.setattr(bench_scale, "run", fake_run)
    said: list[str] = []
    got = bench_scale.run_repeated(2, 7, said.append, duration_s=5.0)
    assert calls == [(7, {"duration_s": 5.0})] * 2
    assert said == ["run 1/2: running", "run 2/2: running"]
    assert got["held_runs"] == 1 and got["runs_n"] == 2 and len(got["runs"]) == 2
    assert got["deadline_miss_rate_max"] == 0.02 and got["pose_timeout_rate_max"] == 0.01
    assert got["link_delivery_rate_min"] == 0.5
    assert got["agent_tick_cpu_ms_median"] == [1.4, None]
    assert got["valid_runs"] == 1 and got["verdicts"] == ["held, valid", "not held, …"]


def test_an_invalid_run_says_why_and_a_failed_one_is_a_result() -> None:
    robot = {"ticks": 100, "leader": None, "counters": {}, "steady_rms_m": None}
    robot |= {"final_error_m": None}
    loop = {"deadline_misses": 0, "skipped_ticks": 0, "loop_jitter_ms": {"p99": 1.0}}
    loop |= {"tick_ms": {"p99": 1.0}, "pose_rtt_ms": {"p99": None}}
    reason = {"what": "instants without their pose", "measured": 0.49, "bound": 0.01,
              "from_s": 0.0, "to_s": 40.0}  # fmt: skip
    validity = {"valid": False, "reasons": [reason], "affected_fraction": 1.0, "causes": []}
    metrics = {
        "robots": {"leader": robot}, "runtime": {"leader": loop, "world": {"cpu_pct": 3.0}},
        "links": {}, "duration_s": 40.0, "period_s": 0.1, "all_settled": True,
        "formation_settle_time_s": 0.0, "settle_threshold_m": 0.2, "teardown": {"roles": {}},
        "validity": validity,
    }  # fmt: skip
    got = summarize_run(metrics, 1)
    assert got["valid"] is False and got["formation_held"] is True
    assert got["verdict"] == "held, invalid because 49 % of instants without their pose (0–40 s)"
    metrics["validity"] = {**validity, "valid": True, "reasons": []}
    assert summarize_run(metrics, 1)["verdict"] == "held, valid"
    failed = bench_scale._failed(1, ["synform up: f57 (pid 9) exited with code 1", ""])
    assert failed["formation_held"] is False and failed["valid"] is False
    assert failed["verdict"] == (
        "not held, invalid because synform up failed (exit 1): "
        "synform up: f57 (pid 9) exited with code 1"
    )
