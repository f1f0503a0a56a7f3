"""``synform scenario show`` prints the scenario exactly as the emulator serves it."""

from __future__ import annotations

import json
import subprocess

from runtime_procs import synform

from synform.scenario.loading import load_scenario, resolve_scenario


def test_show_prints_the_served_body_with_overrides() -> None:
    out = subprocess.run(
        synform("scenario", "show", "paper_4_1_line", "--set", "robots.f1.rho_m=2.5"),
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    shown = json.loads(out.stdout)
    want = load_scenario(resolve_scenario("paper_4_1_line"), ["robots.f1.rho_m=2.5"])
    assert shown == want.model_dump(mode="json")
    assert shown["robots"]["f1"]["rho_m"] == 2.5


def test_show_refuses_a_bad_override_in_one_line() -> None:
    out = subprocess.run(
        synform("scenario", "show", "default", "--set", "robots.f1.rho_m=-1"),
        capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2 and "rho_m" in out.stderr and len(out.stderr.splitlines()) == 1


def test_tree_writes_a_scenario_the_sim_loads(tmp_path) -> None:
    path = tmp_path / "tree.toml"
    out = subprocess.run(
        synform("scenario", "tree", "--agents", "7", "--branching", "3", "--out", str(path)),
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert out.stdout.strip() == f"{path}: 7 robots"
    scn = load_scenario(path)
    assert len(scn.robots) == 7
    # A balanced 3-ary tree: f1..f3 follow the root, f4..f6 follow f1 and f2.
    assert [scn.robots[f"f{i}"].leader for i in range(1, 7)] == [
        "leader", "leader", "leader", "f1", "f1", "f1",
    ]  # fmt: skip
