"""A user's world model through the plugin loader: ``world.model = "module:attr"`` (top
level or per robot) with ``model_params``, resolved and built at validation (every bad
plugin one line naming the field, exit 2), run by the sim shell, reported in ``plugins``;
a model that fails at run time stops only its robot, counted and logged once."""

from __future__ import annotations

import math
import subprocess
import textwrap
from pathlib import Path

import pytest
from plugin_helpers import assert_refused_before_running, plugin_module
from runtime_procs import synform

from synform import api
from synform.assembly import check_plugins, robot_world
from synform.scenario.loading import load_scenario
from synform.sim_world.world import World

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "wheel_radius" / "scenario.toml"

FAILING = """
    import math
    from synform.api import MotorParams, Unicycle

    class FailsAfter:
        def __init__(self, world, after_s=1.0, how="raise"):
            self.after_s, self.how = after_s, how
            self.unicycle = Unicycle(MotorParams())

        def step(self, state, command, t_s, dt_s):
            if t_s + dt_s > self.after_s:
                if self.how == "raise":
                    raise ZeroDivisionError("planted in the model")
                return (math.nan, 0.0, 0.0, 0.0, 0.0)
            return self.unicycle.step(state, command, t_s, dt_s)
"""


def _module(tmp_path: Path, body: str) -> str:
    return plugin_module(tmp_path, body, "wm")


def _scenario(tmp_path: Path, world: str = "", f1_world: str = "", duration_s: float = 4.0) -> Path:
    """A leader and two followers; ``world`` / ``f1_world``: TOML lines of the top-level
    ``[world]`` table and of ``robots.f1.world``."""
    text = f"""
        duration_s = {duration_s}
        plugin_paths = ["."]
        [world]
        {world}
        [network]
        delay = {{ dist = "constant", delay_s = 0.0 }}
        [robots.leader]
        reference = {{ v_mps = 1.0, w_radps = 0.0 }}
        [robots.f1]
        leader = "leader"
        rho_m = 1.0
        phi_deg = 30.0
        pose = {{ x_m = -1.0, y_m = -0.5 }}
        world = {{ {f1_world} }}
        [robots.f2]
        leader = "leader"
        rho_m = 1.0
        phi_deg = -30.0
        pose = {{ x_m = -1.0, y_m = 0.5 }}
    """
    path = tmp_path / "scenario.toml"
    path.write_text(textwrap.dedent(text))
    return path


# -- loading: every bad world model is one line naming the field --------------------------


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("import", r"^world\.model: '.*:X': module '.*' does not import \(RuntimeError: boom\)$"),
        ("attr", r"^world\.model: '.*:Missing': module '.*' has no attribute 'Missing'$"),
        ("protocol", r"^world\.model: '.*:NotOne' is not a world model: it lacks step$"),
        ("params", r"^world\.model_params: .*:Wheel rejected them \(ValueError: track_m -1"),
        ("built", r"^world\.model: '.*:factory' built a int, which is not a world model: it la"),
        ("unknown", r"^world\.model: unknown world model 'nope' \(built-in: unicycle; or 'mod"),
        ("builtin", r"^world\.model_params: the built-in unicycle takes no params"),
        ("robot", r"^robots\.f1\.world\.model: '.*:NotOne' is not a world model: it lacks step$"),
    ],
)
def test_bad_world_models_are_one_line_naming_the_field(
    tmp_path: Path, kind: str, needle: str
) -> None:
    bodies = {
        "import": "raise RuntimeError('boom')\nX = 1\n",
        "attr": "X = 1\n",
        "protocol": "class NotOne:\n    pass\n",
        "robot": "class NotOne:\n    pass\n",
        "built": "def factory(world):\n    return 3\n",
        "params": (
            "class Wheel:\n    def __init__(self, world, track_m=0.3):\n"
            "        if track_m <= 0:\n            raise ValueError(f'track_m {track_m} <= 0')\n"
            "    def step(self, state, command, t_s, dt_s):\n        return state\n"
        ),
    }
    attr = {"import": "X", "attr": "Missing", "protocol": "NotOne", "robot": "NotOne"}
    world, f1 = "", ""
    if kind in bodies:
        name = f'"{_module(tmp_path, bodies[kind])}:{attr.get(kind, kind.title())}"'
        name = name.replace(":Built", ":factory").replace(":Params", ":Wheel")
        if kind == "robot":
            f1 = f"model = {name}"
        else:
            world = f"model = {name}" + ("\nmodel_params = { track_m = -1.0 }" * (kind == "params"))
    elif kind == "unknown":
        world = 'model = "nope"'
    else:
        world = 'model = "unicycle"\nmodel_params = { k = 1 }'
    with pytest.raises(api.ScenarioError, match=needle) as exc:
        check_plugins(load_scenario(_scenario(tmp_path, world, f1)))
    assert "\n" not in str(exc.value)


def test_a_bad_world_model_exits_2_before_anything_runs(tmp_path: Path) -> None:
    mod = _module(tmp_path, "class NotOne:\n    pass\n")
    path = _scenario(tmp_path, f'model = "{mod}:NotOne"')
    assert_refused_before_running(path, "world.model", "is not a world model")


def test_a_robots_own_model_overrides_the_top_level_one_with_its_own_params(
    tmp_path: Path,
) -> None:
    mod = _module(tmp_path, FAILING)
    top = f'model = "{mod}:FailsAfter"\nmodel_params = {{ after_s = 100.0 }}'
    scn = load_scenario(_scenario(tmp_path, top, f'model = "{mod}:FailsAfter"'))
    assert set(scn.plugins) == {"world.model", "robots.f1.world.model"}
    check_plugins(scn)
    f1, f2 = robot_world(scn, "f1"), robot_world(scn, "f2")
    assert f1 is not None and f2 is not None
    assert f1.build().model.after_s == 1.0  # its own model, without the top level's params
    assert f2.build().model.after_s == 100.0
    # a robot's own params alone go to the top level's model
    scn = load_scenario(_scenario(tmp_path, top, "model_params = { after_s = 7.0 }"))
    assert set(scn.plugins) == {"world.model"}
    f1 = robot_world(scn, "f1")
    assert f1 is not None and f1.build().model.after_s == 7.0


# -- the example --------------------------------------------------------------------------


def _steady(m: dict) -> list[float]:
    return [m["robots"][r]["steady_rms_m"] for r in ("f1", "f2")]


def test_the_wheel_radius_example_runs_and_is_the_unicycle_without_error() -> None:
    m = api.simulate(EXAMPLE)
    assert [p["field"] for p in m["plugins"]] == ["world.model"]
    assert m["plugins"][0]["module"] == "wheel_radius"
    assert m["robots"]["f1"]["counters"]["world_model_errors"] == 0
    # 1 % / −1 % wheels: a turn bias of v·Δ/b ≈ 0.067 rad/s the MPC (no integral action)
    # leaves as a steady offset of about 0.12 m.
    assert all(0.08 < e < 0.2 for e in _steady(m))
    # With exact wheels, the built-in unicycle's numbers exactly (on the world's modelled
    # path, which a null pose noise also takes).
    null = "world.pose_noise.sigma_xy_m=0.0"
    exact = api.simulate(
        EXAMPLE, ["world.model_params.right_error=0.0", "world.model_params.left_error=0.0", null]
    )
    builtin = api.simulate(EXAMPLE, ["world.model=unicycle", "world.model_params={}", null])
    assert builtin["plugins"] == []
    assert "world_model_errors" not in builtin["robots"]["f1"]["counters"]
    assert _steady(exact) == _steady(builtin) and all(e < 0.02 for e in _steady(exact))
    for rid in ("leader", "f1", "f2"):
        assert exact["robots"][rid]["final_error_m"] == builtin["robots"][rid]["final_error_m"]
    assert api.simulate(EXAMPLE)["robots"]["f1"]["steady_rms_m"] == _steady(m)[0]


# -- run time: a failing model stops only its robot ---------------------------------------


@pytest.mark.parametrize("how", ["raise", "nan"])
def test_a_failing_model_stops_its_robot_where_it_was(tmp_path: Path, how: str) -> None:
    mod = _module(tmp_path, FAILING)
    f1 = f'model = "{mod}:FailsAfter", model_params = {{ how = "{how}" }}'
    scn = load_scenario(_scenario(tmp_path, f1_world=f1))
    world = World({"f1": (0.0, 0.0, 0.0)}, worlds={"f1": robot_world(scn, "f1")})
    world.apply("f1", 0.0, (1.0, 0.0))
    before = world.pose_at("f1", 1.0)
    assert before == pytest.approx((1.0, 0.0, 0.0))
    world.apply("f1", 1.0, (1.0, 0.5))
    assert world.model_failures() == {}
    stopped = world.pose_at("f1", 1.5)  # the step to 1.5 fails: stopped at 1.0
    assert stopped == pytest.approx(before) and all(map(math.isfinite, stopped))
    assert world.velocity_at("f1", 2.0) == (0.0, 0.0)
    world.apply("f1", 2.0, (1.0, 0.0))
    assert world.pose_at("f1", 5.0) == stopped
    (tb,) = world.model_failures().values()
    assert tb.startswith("Traceback") and ("planted in the model" in tb) == (how == "raise")


def test_sim_counts_a_failing_model_logs_it_once_and_the_fleet_goes_on(tmp_path: Path) -> None:
    mod = _module(tmp_path, FAILING)
    path = _scenario(tmp_path, f1_world=f'model = "{mod}:FailsAfter"', duration_s=3.0)
    m = api.simulate(path)
    counters = {rid: m["robots"][rid]["counters"] for rid in ("leader", "f1", "f2")}
    assert counters["f1"]["world_model_errors"] == 1
    assert "world_model_errors" not in counters["f2"]  # the built-in model: not counted
    assert m["robots"]["f1"]["final_error_m"] > 1.0  # it stopped; its leader went on
    assert m["robots"]["f2"]["final_error_m"] < 0.5
    out = subprocess.run(
        synform("sim", str(path), "--quiet", "--out", str(tmp_path / "run")),
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("ZeroDivisionError: planted in the model") == 1
    assert "f1: its world model raised; stopped (world_model_errors)" in out.stderr
    log = (tmp_path / "run" / "world_model_errors.log").read_text()
    assert log.startswith("f1's world model: Traceback") and "planted in the model" in log


def test_an_entry_point_names_a_world_model_and_scenario_show_reports_it(tmp_path: Path) -> None:
    mod = _module(tmp_path, FAILING)
    dist = tmp_path / "acme_world-0.4.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-world\nVersion: 0.4.0\n")
    group = f"[synform.world_models]\nacme-{mod} = {mod}:FailsAfter\n"
    (dist / "entry_points.txt").write_text(group)
    path = _scenario(tmp_path, f'model = "acme-{mod}"\nmodel_params = {{ after_s = 100.0 }}')
    p = load_scenario(path).plugins["world.model"]
    assert (p.module, p.distribution, p.version) == (mod, "acme-world", "0.4.0")
    m = api.simulate(path, duration_s=1.0)
    assert m["plugins"] == [p.report()]
    assert {m["robots"][r]["counters"]["world_model_errors"] for r in ("leader", "f1", "f2")} == {0}
    out = subprocess.run(
        synform("scenario", "show", str(path)), capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert f"plugin world.model = acme-{mod}: module {mod} (acme-world 0.4.0)" in out.stderr
