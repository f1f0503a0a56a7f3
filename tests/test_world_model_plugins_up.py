"""A user's world model runs in ``synform up``'s world process: the served scenario's
``plugin_paths`` (absolute) reach it, it resolves and builds the model itself, and a model
that fails there stops only its robot, counted in the metrics and logged once.

Nothing is waited for but the end of ``up`` (its own start timeout, 90 s, bounds the
start-up; then the run's 8 s and its stop; 300 s is above their sum). The failing model
raises on the first step past 1 s of true time, whatever the timing, so the counters are
exact; the errors have margins a loaded machine cannot cross: in the sim after 8 s the
followers are 0.14 m and 0.10 m from their slots, while a robot stopped after 1 s is more
than 8 m from a slot its leader has taken 8 m away at 1 m/s (the bounds: 1.5 m and 3 m).
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from runtime_procs import run_to_end, synform
from test_world_model_plugins import EXAMPLE, FAILING

from synform.runtime.transport import free_endpoint

pytestmark = pytest.mark.realtime
LONG_RUN_S = 15  # about how long this module runs: the longest start first (conftest)


def test_the_wheel_radius_example_runs_in_ups_world_and_a_failing_model_stops_its_robot(
    tmp_path: Path,
) -> None:
    (tmp_path / "failing_model.py").write_text(textwrap.dedent(FAILING))
    out = tmp_path / "run"
    args = ["up", str(EXAMPLE), "--duration", "8", "--listen", free_endpoint(), "--quiet"]
    sets = [
        "--set", f"plugin_paths={json.dumps([str(tmp_path), '.'])}",
        "--set", 'robots.f1.world.model="failing_model:FailsAfter"',
    ]  # fmt: skip
    code, err, leftovers = run_to_end(synform(*args, "--out", str(out), *sets), timeout_s=300)
    assert code == 0, err
    assert not leftovers
    m = json.loads((out / "metrics.json").read_text())
    assert {p["field"]: p["module"] for p in m["plugins"]} == {
        "world.model": "wheel_radius",
        "robots.f1.world.model": "failing_model",
    }
    f1, f2 = m["robots"]["f1"], m["robots"]["f2"]
    assert f1["counters"]["world_model_errors"] == 1 and f1["final_error_m"] > 3.0
    assert f2["counters"]["world_model_errors"] == 0 and f2["final_error_m"] < 1.5
    log = (out / "logs" / "world.log").read_text()
    assert log.count("ZeroDivisionError: planted in the model") == 1
    assert "robot f1: its world model raised; stopped where it was" in log
