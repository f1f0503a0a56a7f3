"""``robots.<id>.actuator = "saturate"``: the world clips a command at the robot's limits and
counts it; the default (and the paper's scenarios) applies every command as sent."""

from __future__ import annotations

import json
import subprocess

import pytest
from runtime_procs import synform

from synform import assembly
from synform.messages import CommandMsg
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.ground_truth import GroundTruth


def _truth(actuator: str) -> GroundTruth:
    scn = load_scenario(resolve_scenario("paper_4_1_line"), [f"robots.f1.actuator={actuator}"])
    return GroundTruth(assembly.run_spec(scn))


@pytest.mark.parametrize(("actuator", "moved_m"), [("ideal", 5.0), ("saturate", 2.0)])
def test_the_world_clips_a_command_only_when_asked(actuator: str, moved_m: float) -> None:
    gt = _truth(actuator)
    x0, y0, _ = gt.pose("f1", 0.0)
    gt.command(CommandMsg("f1", 1, 0, 5.0, 0.0), 0.0)  # v_max_mps is 2
    x1, y1, _ = gt.pose("f1", 1.0)
    assert ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 == pytest.approx(moved_m)


def test_bundled_scenarios_keep_ideal_actuators_and_saturation_is_counted(tmp_path) -> None:
    for name in ("paper_4_1_line", "paper_4_1_circle", "paper_4_2", "paper_4_3"):
        scn = load_scenario(resolve_scenario(name))
        assert {r.actuator for r in scn.robots.values()} == {"ideal"}, name
    out = {}
    for actuator in ("ideal", "saturate"):
        path = tmp_path / f"{actuator}.json"
        subprocess.run(
            synform("sim", "paper_4_1_line", "--duration", "5", "--json", str(path), "--quiet",
                    "--set", f"robots.f2.actuator={actuator}"),
            check=True, capture_output=True,
        )  # fmt: skip
        out[actuator] = json.loads(path.read_text())["robots"]["f2"]
    # The I/O-linearization baseline commands beyond its limits at the start (its jumps).
    assert out["ideal"]["saturated_ticks"] == 0 and out["ideal"]["max_abs_v"] > 2.0
    assert out["saturate"]["saturated_ticks"] > 0
