"""The scenario's ``[world]`` table and ``robots.<id>.world``: inheritance key by key, and
bad input as one-line errors naming the field (exit 2)."""

from __future__ import annotations

import subprocess

import pytest
from runtime_procs import synform

from synform import assembly
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.motors import MotorParams
from synform.sim_world.pose_noise import PoseNoiseParams


def _load(*sets: str):
    return load_scenario(resolve_scenario("default"), list(sets))


def test_a_robot_inherits_the_world_and_overrides_it_key_by_key() -> None:
    scn = _load(
        "world={pose_noise={sigma_xy_m=0.01}, motors={tau_v_s=0.1}}",
        "robots.f2.world={motors={tau_w_s=0.2}}",
    )
    f1, f2 = assembly.robot_world(scn, "f1"), assembly.robot_world(scn, "f2")
    assert f1 is not None and f2 is not None
    assert f1.pose_noise == f2.pose_noise == PoseNoiseParams(sigma_xy_m=0.01)
    assert f1.motors == MotorParams(tau_v_s=0.1)
    assert f2.motors == MotorParams(tau_w_s=0.2)  # its own table replaces the key


def test_without_a_world_table_every_robot_is_ideal() -> None:
    scn = _load()
    assert all(assembly.robot_world(scn, rid) is None for rid in scn.robots)


GE0 = "Input should be greater than or equal to 0"
FINITE = "Input should be a finite number"
HORIZON = "s is longer than the controller's horizon (1 s)"


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("world.pose_noise={sigma_xy_m=-0.1}", f"world.pose_noise.sigma_xy_m: {GE0}"),
        ("world.pose_noise={sigma_theta_rad=nan}", f"world.pose_noise.sigma_theta_rad: {FINITE}"),
        ("world.motors={tau_v_s=inf}", f"world.motors.tau_v_s: {FINITE}"),
        ("world.pose_noise={tau_s=-1.0}", f"world.pose_noise.tau_s: {GE0}"),
        ("world.motors={delay_s=1.5}", f"world.motors.delay_s: 1.5 {HORIZON}"),
        (
            "robots.f3.world={motors={delay_s=2.0}}",
            f"robots.f3.world.motors.delay_s: 2.0 {HORIZON}",
        ),
        ('world.model="pkg.mod:Class"', "world.model: 'pkg.mod:Class': module 'pkg.mod' does not"),
        ("world.slip={sigma_v_frac=2.0}", "world.slip.sigma_v_frac: Input should be less than"),
        ("world.disturbances=[{vx_mps=1, from_s=3, to_s=1}]", "world.disturbances.0.to_s: to_s"),
        ("world.pose_noise={sigma=0.1}", "world.pose_noise.sigma: Extra inputs are not permitted"),
    ],
)
def test_bad_world_input_is_a_one_line_error_naming_the_field(setting: str, message: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        _load(setting)
    text = str(exc.value)
    assert text.startswith(message) and "\n" not in text


def test_the_cli_exits_2_on_a_bad_world() -> None:
    out = subprocess.run(
        synform("sim", "default", "--quiet", "--set", 'world.model="mine"'),
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 2
    assert "world.model: unknown world model 'mine' (built-in: unicycle;" in out.stderr
