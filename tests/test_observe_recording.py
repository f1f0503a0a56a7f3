"""A Rerun recording of a sim run holds every robot's entities with the run's own numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from click.testing import CliRunner
from rrd import read_rrd

from synform.cli.main import cli
from synform.observe.recording import FormationLogger, local_timeline, record_run
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import SimResult, simulate
from synform.sim_world.formation import desired_pose
from synform.sim_world.records import TickRecord


@pytest.fixture(scope="module")
def run() -> SimResult:
    # 8 s of §4.3: every follower moves and f1, f3 meet a syn point (seed 1).
    return simulate(load_scenario(resolve_scenario("paper_4_3"), []), duration_s=8.0)


@pytest.fixture(scope="module")
def rrd(run: SimResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    dropped = record_run(path, run.scenario, run.ticks, run.samples, run.events)
    assert dropped == 0
    return path


def test_every_robot_has_its_entities(run: SimResult, rrd: Path) -> None:
    cols = read_rrd(rrd)
    for rid in run.scenario.robots:
        for ent in ("map/robots", "map/trails", "series/v_mps", "series/w_radps"):
            assert f"/{ent}/{rid}" in cols, f"{ent}/{rid}"
    for _, f in run.scenario.links:
        for ent in (
            "map/slots",
            "map/links",
            "series/formation_error_m",
            "series/tracking",
            "series/sync/phase_error_s",
            "series/sync/offset_steps",
            "sync/state",
        ):
            assert f"/{ent}/{f}" in cols, f"{ent}/{f}"
    assert "/log" in cols
    reader = rr.chunk.RrdReader(rrd)
    assert reader.blueprints(), "the blueprint travels with the recording"


def test_velocities_match_ticks_on_both_timelines(run: SimResult, rrd: Path) -> None:
    cols = read_rrd(rrd)
    for rid, rows in run.ticks.items():
        v = cols[f"/series/v_mps/{rid}"]
        assert np.allclose(v["true_time"], [r.t_true_s for r in rows], atol=1e-8)
        assert np.allclose(v[local_timeline(rid)], [r.t_local_s for r in rows], atol=1e-8)
        assert [s[0] for s in v["Scalars:scalars"]] == pytest.approx([r.v_cmd for r in rows])
        w = cols[f"/series/w_radps/{rid}"]
        assert [s[0] for s in w["Scalars:scalars"]] == pytest.approx([r.w_cmd for r in rows])


def test_tracking_and_formation_error_match_the_run(run: SimResult, rrd: Path) -> None:
    cols = read_rrd(rrd)
    for _, f in run.scenario.links:
        rows = [r for r in run.ticks[f] if r.e_x is not None]
        assert rows, f"{f} computed a tracking error"
        tr = cols[f"/series/tracking/{f}"]
        assert np.allclose(
            tr["Scalars:scalars"], [[r.e_x, r.e_y, r.e_theta] for r in rows], atol=1e-12
        )
        fe = cols[f"/series/formation_error_m/{f}"]
        assert np.allclose(fe["true_time"], run.samples.t_s, atol=1e-8)
        got = [s[0] for s in fe["Scalars:scalars"]]
        assert np.allclose(got, run.samples.formation_error_m[f], atol=1e-12)


def test_map_arrows_and_slots_follow_true_poses(run: SimResult, rrd: Path) -> None:
    cols = read_rrd(rrd)
    for rid, poses in run.samples.poses.items():
        origins = [o[0] for o in cols[f"/map/robots/{rid}"]["Arrows2D:origins"]]
        assert np.allclose(origins, [p[:2] for p in poses], atol=1e-5)  # float32 on the wire
    for leader, f in run.scenario.links:
        fr = run.scenario.robots[f]
        want = [
            desired_pose(*p, fr.rho_m, fr.phi_rad)[:2]  # type: ignore[arg-type]
            for p in run.samples.poses[leader]
        ]
        slots = [o[0] for o in cols[f"/map/slots/{f}"]["Arrows2D:origins"]]
        assert np.allclose(slots, want, atol=1e-5)


def test_syn_points_are_markers_and_log_lines(run: SimResult, rrd: Path) -> None:
    cols = read_rrd(rrd)
    syn = [e for e in run.events if e["event"] == "syn_point"]
    assert syn, "the 8 s run has syn points"
    text = " ".join(t[0] for t in cols["/log"]["TextLog:text"])
    for ev in syn:
        marks = cols[f"/series/syn_points/{ev['robot']}"]
        assert any(abs(t - ev["t_s"]) < 1e-8 for t in marks["true_time"])
        assert f"{ev['robot']}: syn_point" in text
    off = cols["/series/sync/offset_steps/f1"]
    first_syn = min(e["t_s"] for e in syn if e["robot"] == "f1")
    pairs = list(zip(off["true_time"], (o[0] for o in off["Scalars:scalars"]), strict=True))
    before = {o for t, o in pairs if t < first_syn}
    after = [o for t, o in pairs if t >= first_syn]
    assert before and after and after[0] not in before, "the estimate jumps at the syn point"
    states = {s[0] for s in cols["/sync/state/f1"]["StateChange:state"]}
    assert "waiting" in states and "fresh" in states


def _tick(**kw: object) -> TickRecord:
    base: dict = dict(
        robot="f1", step=0, t_true_s=0.0, t_local_s=0.0, x=0.0, y=0.0, theta=0.0,
        v_cmd=0.0, w_cmd=0.0, e_x=None, e_y=None, e_theta=None, action="control",
        status="fresh", seq_used=None, ahead_steps=None, idx=None, syn_point=False,
        phase_error_s=None, solve_ms=None,
    )  # fmt: skip
    base.update(kw)
    return TickRecord(**base)


def test_bad_records_are_counted_not_logged(tmp_path: Path) -> None:
    scn = load_scenario(resolve_scenario("paper_4_3"), [])
    stream = rr.RecordingStream("synform-test")
    stream.save(tmp_path / "bad.rrd")
    log = FormationLogger(scn, stream)
    log.tick(_tick(robot="nobody"))
    log.tick(_tick(v_cmd=math.nan))
    log.world(1.0, {"leader": (0.0, math.inf, 0.0), "ghost": (0.0, 0.0, 0.0)})
    log.event({"event": "syn_point", "robot": "f1"})  # no time
    log.tick(_tick(t_true_s=1.0, v_cmd=0.5))
    stream.flush()
    stream.disconnect()
    assert log.dropped == 5
    cols = read_rrd(tmp_path / "bad.rrd")
    assert [s[0] for s in cols["/series/v_mps/f1"]["Scalars:scalars"]] == [0.5]
    assert "/map/robots/leader" not in cols


def test_sim_record_option_writes_a_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "cli.rrd"
    res = CliRunner().invoke(
        cli, ["sim", "paper_4_1_line", "--duration", "2", "--quiet", "--record", str(path)]
    )
    assert res.exit_code == 0, res.output
    cols = read_rrd(path)
    assert {"/map/robots/leader", "/map/robots/f1", "/map/robots/f2"} <= set(cols)
    assert max(cols["/series/v_mps/leader"]["true_time"]) == pytest.approx(2.0, abs=0.11)


def test_footprints_and_collisions_are_on_the_map(tmp_path: Path) -> None:
    scn = load_scenario(
        resolve_scenario("paper_4_3"), ["obstacles=[{x_m=10.0,y_m=0.0,radius_m=0.5}]"]
    )
    stream = rr.RecordingStream("synform-test")
    stream.save(tmp_path / "fp.rrd")
    log = FormationLogger(scn, stream)
    start = {rid: (r.pose.x_m, r.pose.y_m, 0.0) for rid, r in scn.robots.items()}
    log.world(0.0, start)
    log.world(0.1, {**start, "leader": (9.5, 0.0, 0.0)})  # into the obstacle: one contact
    log.world(0.2, {**start, "leader": (9.4, 0.0, 0.0)})  # still the same contact
    log.world(0.3, start)
    stream.flush()
    stream.disconnect()
    cols = read_rrd(tmp_path / "fp.rrd")
    for rid in scn.robots:
        assert f"/map/footprints/{rid}" in cols
    marks = cols["/map/collisions"]["Points2D:positions"]
    assert len(marks) == 1 and marks[0] == [[9.5, 0.0]]
    lines = [t[0] for t in cols["/log"]["TextLog:text"] if "collision" in t[0]]
    assert lines == ["leader: collision with obstacles.0"]
