"""The plugin API as a user meets it: a controller or leader estimator of their own, named
in a scenario, run by the sim shell through the same core as the built-ins; bad plugins
rejected with one line naming the field; a plugin that fails at run time stops only its
robot; the examples run and keep their documented numbers."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
from plugin_helpers import assert_refused_before_running, plugin_module
from runtime_procs import synform

from synform import api
from synform.agents.alg1_unified_control import AgentSpec, UnifiedAgent
from synform.agents.control.mpc import MpcParams
from synform.assembly import check_plugins
from synform.scenario.loading import load_scenario
from synform.sim.simulator import simulate as sim_run
from synform.sim_world.unicycle import rollout

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _module(tmp_path: Path, body: str) -> str:
    return plugin_module(tmp_path, body, "plug")


def _scenario(tmp_path: Path, f1: str, duration_s: float = 6.0) -> Path:
    """A leader and two followers: f1 as ``f1`` (TOML lines) says, f2 the built-in MPC."""
    text = f"""
        duration_s = {duration_s}
        plugin_paths = ["."]
        [network]
        delay = {{ dist = "constant", delay_s = 0.0 }}
        [robots.leader]
        reference = {{ v_mps = 1.0, w_radps = 0.0 }}
        [robots.f1]
        leader = "leader"
        rho_m = 1.0
        phi_deg = 30.0
        pose = {{ x_m = -1.0, y_m = -0.5 }}
        {{f1}}
        [robots.f2]
        leader = "leader"
        rho_m = 1.0
        phi_deg = -30.0
        pose = {{ x_m = -1.0, y_m = 0.5 }}
    """
    text = textwrap.dedent(text).replace("{f1}", f1)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


CONSTANT = """
    from synform.api import ControlOutput

    class Constant:
        def __init__(self, setup, v=0.5, w=0.0):
            if v > setup.bounds.v_max_mps:
                raise ValueError(f"v {v} beyond v_max_mps")
            self.v, self.w, self.calls = v, w, 0

        def control(self, view):
            self.calls += 1
            if self.calls == FAIL_AT:
                raise ZeroDivisionError("planted fault")
            return ControlOutput((self.v, self.w) if self.calls != NAN_AT else (float("nan"), 0.0))
"""


def _constant(tmp_path: Path, fail_at: int = -1, nan_at: int = -1) -> str:
    head = f"FAIL_AT = {fail_at}\nNAN_AT = {nan_at}\n"
    return _module(tmp_path, head + textwrap.dedent(CONSTANT))


# -- loading: every bad plugin is one line naming the field -------------------------------


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("import", r"robots\.f1\.controller: '.*:X': module '.*' does not import \(Runtime"),
        ("attr", r"robots\.f1\.controller: '.*:Missing': module '.*' has no attribute 'Missing'"),
        ("protocol", r"robots\.f1\.controller: '.*:NotOne' is not a controller: it lacks control"),
        ("params", r"robots\.f1\.controller_params: .*:Constant rejected them \(ValueError: v 9"),
        ("built", r"robots\.f1\.controller: '.*:factory' built a int, which is not a controller"),
        ("unknown", r"robots\.f1\.controller: unknown controller 'nope' \(built-in: mpc, io_lin"),
    ],
)
def test_bad_plugins_are_one_line_naming_the_field(tmp_path: Path, kind: str, needle: str) -> None:
    bodies = {
        "import": "raise RuntimeError('boom')\nX = 1\n",
        "attr": "X = 1\n",
        "protocol": "class NotOne:\n    pass\n",
        "built": "def factory(setup):\n    return 3\n",
    }
    if kind in bodies:
        mod = _module(tmp_path, bodies[kind])
        attr = {"import": "X", "attr": "Missing", "protocol": "NotOne", "built": "factory"}[kind]
        f1 = f'controller = "{mod}:{attr}"'
    elif kind == "params":
        f1 = f'controller = "{_constant(tmp_path)}:Constant"\ncontroller_params = {{ v = 9.0 }}'
    else:
        f1 = 'controller = "nope"'
    with pytest.raises(api.ScenarioError, match=needle) as exc:
        check_plugins(load_scenario(_scenario(tmp_path, f1)))
    assert "\n" not in str(exc.value)


def test_a_bad_plugin_exits_2_before_anything_runs(tmp_path: Path) -> None:
    mod = _module(tmp_path, "class NotOne:\n    pass\n")
    path = _scenario(tmp_path, f'controller = "{mod}:NotOne"')
    assert_refused_before_running(path, "robots.f1.controller", "is not a controller")


def test_a_robot_the_scenario_lacks_is_named_with_the_robots_it_has() -> None:
    out = subprocess.run(
        synform("sim", "default", "--set", "robots.f9.delay_mode=envelope"),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    assert "'f9' is not a robot of the scenario (robots: leader, f1, f2, f3, f4)" in out.stderr
    assert "reference" not in out.stderr  # not the unrelated field a new robot would miss


def test_plugin_paths_are_relative_to_the_scenario_and_served_absolute(tmp_path: Path) -> None:
    sub = tmp_path / "plugins"
    sub.mkdir()
    mod = _constant(sub)
    path = _scenario(tmp_path, f'controller = "{mod}:Constant"')
    path.write_text(path.read_text().replace('plugin_paths = ["."]', 'plugin_paths = ["plugins"]'))
    scn = load_scenario(path)
    assert scn.plugin_paths == (str(sub.resolve()),)
    assert scn.plugins["robots.f1.controller"].module == mod


def test_an_entry_point_names_a_plugin_and_its_distribution(tmp_path: Path) -> None:
    mod = _constant(tmp_path)
    dist = tmp_path / "acme_ctrl-1.2.3.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-ctrl\nVersion: 1.2.3\n")
    group = f"[synform.controllers]\nacme-{mod} = {mod}:Constant\n"
    (dist / "entry_points.txt").write_text(group)
    scn = load_scenario(_scenario(tmp_path, f'controller = "acme-{mod}"'))
    p = scn.plugins["robots.f1.controller"]
    assert (p.module, p.distribution, p.version) == (mod, "acme-ctrl", "1.2.3")
    metrics = api.simulate(_scenario(tmp_path, f'controller = "acme-{mod}"'), duration_s=1.0)
    assert metrics["plugins"] == [p.report()]


# -- the core around the call --------------------------------------------------------------


def _follower(factory) -> UnifiedAgent:
    p = MpcParams(horizon=5)
    return UnifiedAgent(AgentSpec("f1", "leader", 1.0, 0.0, mpc=p, controller_factory=factory))


def _leader_msg(step: int) -> api.Received:
    traj = np.tile([0.0, 0.0, 0.0, 1.0, 0.0], (11, 1))
    traj[:, 0] = np.arange(11) * 0.1 + step * 0.1
    return api.Received(api.StateMsg("leader", 0, step, step * 0.1, 0.1, traj), step * 0.1)


class _Held:
    """Predicts nothing: the core rolls its command out over the horizon."""

    def __init__(self, setup: api.ControllerSetup, plan: np.ndarray | None = None) -> None:
        self.setup, self.plan, self.views = setup, plan, []

    def control(self, view: api.ControlView) -> api.ControlOutput:
        self.views.append(view)
        return api.ControlOutput((0.4, 0.1), self.plan)


def test_a_controller_without_a_plan_gets_its_command_held_as_prediction() -> None:
    agent = _follower(_Held)
    pose = (-1.0, 0.2, 0.1)
    res = agent.tick(0, 0.0, pose, [_leader_msg(0)])
    assert res.action == "control" and res.command == (0.4, 0.1)
    np.testing.assert_array_equal(res.message.traj, rollout(pose, np.tile([0.4, 0.1], (5, 1)), 0.1))
    view = agent.controller.views[0]
    assert {f.name for f in dataclasses.fields(api.ControlView)} <= set(vars(view))
    assert view.leader == (0.0, 0.0, 0.0, 1.0, 0.0) and view.horizon == 5
    assert view.leader_rows.shape == (6, 5) and view.leader_rows[5, 0] == pytest.approx(0.5)
    assert view.error == pytest.approx(api_error(pose, view))
    assert agent.controller.setup.leader_id == "leader" and agent.controller.setup.rho_m == 1.0


def api_error(pose, view) -> tuple[float, float, float]:
    from synform.agents.tracking_error import tracking_error

    return tracking_error(pose, view.leader[:3], view.rho_m, view.phi_rad, view.d_m)


def test_a_plan_of_the_wrong_shape_is_the_plugins_error_and_stops_the_robot() -> None:
    agent = _follower(lambda setup: _Held(setup, np.zeros((3, 2))))
    agent.velocity = (1.0, 0.0)
    res = agent.tick(0, 0.0, (-1.0, 0.0, 0.0), [_leader_msg(0)])
    assert res.action == "brake" and agent.plugin_errors == 1
    assert "plan: shape (3, 2), expected (5, 2)" in agent.plugin_traceback
    assert res.command[0] == pytest.approx(1.0 - 5.0 * 0.1)  # braking within a_v_max


def _runs(tmp_path: Path, f1: str, duration_s: float = 6.0):
    scn = load_scenario(_scenario(tmp_path, f1, duration_s))
    check_plugins(scn)
    return sim_run(scn)


def test_a_raising_controller_stops_its_robot_and_the_fleet_goes_on(tmp_path: Path) -> None:
    res = _runs(tmp_path, f'controller = "{_constant(tmp_path, fail_at=20)}:Constant"')
    ticks = res.ticks["f1"]
    assert [t.action for t in ticks[:19]] == ["control"] * 19
    assert {t.action for t in ticks[19:]} == {"brake"}
    v = [t.v_cmd for t in ticks[18:]]
    assert v[0] == 0.5 and v[1] == pytest.approx(0.0) and v[-1] == 0.0  # 0.5 m/s ≤ a·δ
    assert res.counters["f1"]["plugin_errors"] == 1
    assert "ZeroDivisionError: planted fault" in res.plugin_tracebacks["f1"]
    assert "plugin_errors" not in res.counters["f2"]
    assert {t.action for t in res.ticks["f2"]} == {"control"}
    assert res.metrics["robots"]["f2"]["settle_time_s"] is not None


def test_a_raising_estimator_stops_its_robot(tmp_path: Path) -> None:
    mod = _module(
        tmp_path,
        """
        from synform.api import LeaderSource

        class Flaky(LeaderSource):
            def reset(self):
                pass

            def _tick(self, step, local_time_s, inbox):
                raise KeyError("no leader here")
        """,
    )
    res = _runs(tmp_path, f'delay_mode = "{mod}:Flaky"')
    assert {t.action for t in res.ticks["f1"]} == {"brake"}
    assert res.counters["f1"]["plugin_errors"] == 1
    assert "leader estimator" in res.plugin_tracebacks["f1"]
    assert res.metrics["robots"]["f2"]["settle_time_s"] is not None


def test_a_malformed_estimate_is_the_estimators_error(tmp_path: Path) -> None:
    mod = _module(
        tmp_path,
        """
        import numpy as np
        from synform.api import LeaderEstimate, LeaderSource, Status

        class Nan(LeaderSource):
            def reset(self):
                pass

            def _tick(self, step, local_time_s, inbox):
                return LeaderEstimate(np.full(5, np.nan), Status.FRESH)
        """,
    )
    res = _runs(tmp_path, f'delay_mode = "{mod}:Nan"', duration_s=2.0)
    assert {t.action for t in res.ticks["f1"]} == {"brake"}
    assert "LeaderEstimate.state: not a finite array" in res.plugin_tracebacks["f1"]


def test_a_non_finite_command_is_refused_and_counted(tmp_path: Path) -> None:
    res = _runs(tmp_path, f'controller = "{_constant(tmp_path, nan_at=10)}:Constant"')
    actions = [t.action for t in res.ticks["f1"]]
    assert actions[9] == "brake" and actions.count("brake") == 1
    assert all(math.isfinite(t.v_cmd) for t in res.ticks["f1"])
    assert res.counters["f1"]["solver_failures"] == 1
    assert "plugin_errors" not in res.counters["f1"]


# -- the public helper and the examples ----------------------------------------------------


def test_simulate_is_deterministic_and_reports_no_plugins_for_built_ins() -> None:
    a = api.simulate("paper_4_1_line", duration_s=3.0)
    b = api.simulate("paper_4_1_line", ["robots.f1.rho_m=1.0"], duration_s=3.0)
    assert a["plugins"] == [] and a["duration_s"] == 3.0
    assert _without_timings(a) == _without_timings(b)


def _without_timings(m: dict) -> dict:
    robots = {r: {k: v for k, v in d.items() if "solve" not in k} for r, d in m["robots"].items()}
    return {**m, "robots": robots}


def test_the_pd_example_holds_its_slots() -> None:
    m = api.simulate(EXAMPLES / "pd_formation" / "scenario.toml")
    assert [p["field"] for p in m["plugins"]] == ["robots.f1.controller", "robots.f2.controller"]
    for rid in ("f1", "f2"):
        r = m["robots"][rid]
        assert r["controller"] == "pd_formation:PdFormation"
        assert r["settle_time_s"] is not None and r["steady_rms_m"] < 0.05


def test_the_kalman_example_tracks_its_leader() -> None:
    m = api.simulate(EXAMPLES / "kalman_leader" / "scenario.toml")
    assert m["plugins"][0]["module"] == "kalman_leader"
    r = m["robots"]["f1"]
    assert r["settle_time_s"] is not None and r["steady_rms_m"] < 0.1


def test_the_tutorial_includes_the_examples_verbatim() -> None:
    doc = (ROOT / "docs" / "plugins.md").read_text()
    for name in (
        "pd_formation/pd_formation.py",
        "kalman_leader/kalman_leader.py",
        "wheel_radius/wheel_radius.py",
    ):
        assert f"```python\n{(EXAMPLES / name).read_text()}```" in doc, name


def test_the_tutorials_sim_commands_run_as_written() -> None:
    """Its ``sh`` blocks, from the repository root, but those of ``up`` and ``docker``
    (the real-time tests' and the image build's)."""
    import sys

    doc = (ROOT / "docs" / "plugins.md").read_text()
    blocks = [b.split("```", 1)[0] for b in doc.split("```sh\n")[1:]]
    blocks = [b for b in blocks if "synform up" not in b and "docker" not in b]
    assert len(blocks) >= 3
    bin_dir = Path(sys.executable).parent
    for block in blocks:
        script = "set -e\n" + block.replace(".venv/bin/", f"{bin_dir}/")
        out = subprocess.run(
            ["bash", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300
        )
        assert out.returncode == 0, (block, out.stderr)


def test_the_api_names_its_version_and_every_export() -> None:
    major, minor, patch = (int(x) for x in api.API_VERSION.split("."))
    assert major >= 1 and minor >= 0 and patch >= 0
    assert all(hasattr(api, name) for name in api.__all__)
    with pytest.raises(ValueError, match="entry point of synform.world_models"):
        api.resolve("flat", api.WORLD_MODELS, "world.model")


def test_sim_prints_a_failing_plugins_traceback_once_and_keeps_it_in_the_run_folder(
    tmp_path: Path,
) -> None:
    path = _scenario(tmp_path, f'controller = "{_constant(tmp_path, fail_at=5)}:Constant"', 2.0)
    out = subprocess.run(
        synform("sim", str(path), "--quiet", "--out", str(tmp_path / "run")),
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("ZeroDivisionError: planted fault") == 1
    assert "f1: a plugin raised; safe stop (plugin_errors)" in out.stderr
    log = (tmp_path / "run" / "plugin_errors.log").read_text()
    assert log.startswith("f1's controller: Traceback") and "planted fault" in log


def test_scenario_show_reports_the_resolved_plugins() -> None:
    out = subprocess.run(
        synform("scenario", "show", str(EXAMPLES / "kalman_leader" / "scenario.toml")),
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert (
        "plugin robots.f1.delay_mode = kalman_leader:ConstantVelocityKalman: "
        "module kalman_leader (no distribution)"
    ) in out.stderr
    served = json.loads(out.stdout)
    assert served["plugin_paths"] == [str(EXAMPLES / "kalman_leader")]
    assert served["robots"]["f1"]["delay_params"] == {"accel_noise_mps2": 0.5}
