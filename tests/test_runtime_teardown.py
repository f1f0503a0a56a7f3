"""`synform up` ends cleanly, run after run: every process of a 20-robot fleet stops on
SIGTERM and exits 0, none needs SIGKILL, and the metrics carry each one's stop time. (An
agent stopped while the world still runs: `test_runtime_hygiene.py`.)"""

from __future__ import annotations

import json
from pathlib import Path

from runtime_procs import synform

from synform.runtime.transport import free_endpoint
from synform.tools.formation_gen import to_toml, tree_scenario

ROBOTS = 20
RUNS = 2  # the second starts where the first left the machine: leftovers would show
LANES = 2  # 22 interpreters starting fill most of the machine: one other fleet beside it
DURATION_S = 2.0  # the run itself is not under test: its start and its end are
UP_S = 180.0  # 22 interpreters starting on a busy 2-core machine, then the run


def test_a_20_robot_fleet_stops_cleanly_run_after_run(procs, tmp_path: Path) -> None:
    raw = tree_scenario(ROBOTS, duration_s=DURATION_S)
    path = tmp_path / "tree.toml"
    path.write_text(to_toml(raw))
    for run in range(RUNS):
        metrics = tmp_path / f"m{run}.json"
        up = procs.start(
            synform("up", str(path), "--quiet", "--listen", free_endpoint(),
                    "--json", str(metrics), "--start-timeout", str(UP_S))
        )  # fmt: skip
        _, err = up.communicate(timeout=2 * UP_S)
        assert up.returncode == 0, (run, err)
        assert "warning" not in err, (run, err)
        teardown = json.loads(metrics.read_text())["teardown"]
        stopped = teardown["processes"]  # the world ended the run by itself
        assert set(stopped) == {*raw["robots"], "emulator"}, run
        unclean = {n: p for n, p in stopped.items() if p["returncode"] != 0 or p["sigkilled"]}
        assert unclean == {}, (run, unclean)
        assert teardown["roles"]["agent"]["n"] == ROBOTS
        assert procs.leftovers() == [], run
