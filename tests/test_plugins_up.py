"""The examples' plugins run unchanged by ``synform up``: real processes, each agent
resolving the served scenario's plugins itself (``plugin_paths`` served absolute). A plugin
that raises in one agent stops that robot only, its traceback once in that agent's log,
counted in the metrics.

Nothing is waited for but the end of ``up`` (its own start timeout, 90 s, bounds the
start-up; then the run's 8 s and its stop; 300 s is above their sum), and the assertions
are on what the run did, with margins a loaded machine cannot cross: a follower that starts
about 4 m from its slot ends well within 1.5 m of it after 8 s (the sim: 0.35 m for the PD
law, 0.18 m for the Kalman filter).
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from runtime_procs import run_to_end, synform

from synform.runtime.transport import free_endpoint

pytestmark = pytest.mark.realtime
LONG_RUN_S = 70  # about how long this module runs: the longest start first (conftest)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RUN_S = 8.0

FAULTY = """
    from pd_formation import PdFormation

    class FailsAt30(PdFormation):
        calls = 0

        def control(self, view):
            self.calls += 1
            if self.calls == 30:
                raise ArithmeticError("planted in the agent process")
            return super().control(view)
"""


def _up(scenario: Path, out: Path, *sets: str) -> dict:
    args = ["up", str(scenario), "--duration", str(RUN_S), "--listen", free_endpoint()]
    code, err, leftovers = run_to_end(
        synform(*args, "--quiet", "--out", str(out), *sets), timeout_s=300
    )
    assert code == 0, err
    assert not leftovers
    return json.loads((out / "metrics.json").read_text())


def test_the_pd_example_runs_in_up_and_a_failing_plugin_stops_only_its_robot(
    tmp_path: Path,
) -> None:
    (tmp_path / "faulty_pd.py").write_text(textwrap.dedent(FAULTY))
    paths = json.dumps([str(tmp_path), "."])
    m = _up(
        EXAMPLES / "pd_formation" / "scenario.toml",
        tmp_path / "run",
        "--set", f"plugin_paths={paths}",
        "--set", "robots.f2.controller=faulty_pd:FailsAt30",
    )  # fmt: skip
    assert [p["name"] for p in m["plugins"]] == ["pd_formation:PdFormation", "faulty_pd:FailsAt30"]
    f1, f2 = m["robots"]["f1"], m["robots"]["f2"]
    assert f1["controller"] == "pd_formation:PdFormation"
    assert "plugin_errors" not in f1["counters"] and f1["final_error_m"] < 1.5
    assert f2["counters"]["plugin_errors"] == 1
    log = (tmp_path / "run" / "logs" / "f2.log").read_text()
    assert log.count("ArithmeticError: planted in the agent process") == 1
    assert "f2: a plugin raised; safe stop" in log
    assert "plugin raised" not in (tmp_path / "run" / "logs" / "f1.log").read_text()


def test_the_kalman_example_runs_in_up(tmp_path: Path) -> None:
    m = _up(EXAMPLES / "kalman_leader" / "scenario.toml", tmp_path / "run")
    assert m["plugins"][0]["name"] == "kalman_leader:ConstantVelocityKalman"
    f1 = m["robots"]["f1"]
    assert f1["counters"]["received"] > 0 and "plugin_errors" not in f1["counters"]
    assert f1["final_error_m"] < 1.5
