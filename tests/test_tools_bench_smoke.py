"""Each bench command runs on a tiny size and writes valid JSON (numbers are not judged)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "synform", "bench", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_bench_mpc_writes_json(tmp_path: Path) -> None:
    res = bench(
        "mpc", "--steps", "20", "--clock", "thread", "--horizon", "10",
        "--json", str(tmp_path / "b.json"),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = json.loads((tmp_path / "b.json").read_text())
    assert out["clock"] == "thread" and out["horizon"] == 10
    for side in ("shipped", "ipopt", "slot"):
        assert {"p50_ms", "p99_ms", "max_ms"} <= set(out[side])
    assert {"speedup_p50", "max_trajectory_diff_m"} <= set(out)


def test_bench_sim_writes_json(tmp_path: Path) -> None:
    res = bench(
        "sim",
        "paper_4_1_line",
        "--repeats",
        "1",
        "--set",
        "duration_s=2",
        "--json",
        str(tmp_path / "s.json"),
    )
    assert res.returncode == 0, res.stderr
    out = json.loads((tmp_path / "s.json").read_text())
    assert out["virtual_s"] == 2.0 and out["speedup_best"] > 0


def test_bench_sim_times_a_generated_tree(tmp_path: Path) -> None:
    res = bench(
        "sim", "--agents", "4", "--repeats", "1", "--set", "duration_s=1",
        "--json", str(tmp_path / "s.json"),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = json.loads((tmp_path / "s.json").read_text())
    assert out["robots"] == 4 and out["scenario"] == "tree_4"
    assert out["robot_s_per_s"] == pytest.approx(4 * out["speedup_best"])


def test_bench_sim_refuses_a_scenario_and_agents_together() -> None:
    res = bench("sim", "default", "--agents", "4")
    assert res.returncode == 2 and "not both" in res.stderr


def test_bench_tick_times_a_follower_that_controls(tmp_path: Path) -> None:
    """The follower's instants run on its leader's fresh trajectories, each one timed."""
    res = bench("tick", "--ticks", "70", "--evict-mb", "1", "--json", str(tmp_path / "t.json"))
    assert res.returncode == 0, res.stderr
    out = json.loads((tmp_path / "t.json").read_text())
    assert out["follower_statuses"] == {"fresh": 20}  # 70 instants less the 50 not timed
    assert out["follower_counters"]["received"] == 69  # every trajectory but the last one
    tick = out["follower_tick_cpu_ms"]
    assert 0 < tick["median"] <= tick["p90"] <= tick["max"]
