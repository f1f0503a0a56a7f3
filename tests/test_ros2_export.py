"""`synform export` writes a run folder as a ROS 2 bag that the standard tools' own readers
open: rosbags (rosbag2 reader, its CDR deserializer and type store) and Foxglove's mcap with
mcap-ros2-support's decoder, which builds its decoder from the ros2msg schema text in the
file. Every message is compared with the run folder's CSVs, read here with the csv module:
poses and commands bit for bit, stamps to the nanosecond, counts exact."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from synform.cli.main import cli
from synform.observe.run_folder import write_run
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import simulate

OBSTACLE = {"x_m": 40.0, "y_m": -30.0, "radius_m": 0.5}  # far away: it changes no motion


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # 10 s of §4.3 (seed 1): five robots, syn points for f1 and f3, so /events is not empty
    ob = ", ".join(f"{k} = {v}" for k, v in OBSTACLE.items())
    scn = load_scenario(resolve_scenario("paper_4_3"), [f"obstacles=[{{{ob}}}]"])
    res = simulate(scn, duration_s=10.0, keep_plans=True)
    out = tmp_path_factory.mktemp("p43") / "run"
    write_run(out, scn, res.metrics, res.ticks, res.samples, res.events, res.plans)
    return out


def _export(*args: str) -> Any:
    return CliRunner().invoke(cli, ["export", *args])


@pytest.fixture(scope="module")
def bag_dir(run_dir: Path) -> Path:
    out = run_dir.parent / "bag"
    res = _export(str(run_dir), "--out", str(out))
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def mcap_file(run_dir: Path) -> Path:
    out = run_dir.parent / "run.mcap"
    res = _export(str(run_dir), "--format", "mcap", "--out", str(out))
    assert res.exit_code == 0, res.output
    return out


# ---- the run folder, read independently of synform -------------------------------------


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _ns(cell: str) -> int:
    return round(float(cell) * 1e9)


def _robots(run_dir: Path) -> list[str]:
    return list(json.loads((run_dir / "scenario.json").read_text())["robots"])


def _followers(run_dir: Path) -> list[str]:
    robots = json.loads((run_dir / "scenario.json").read_text())["robots"]
    return [r for r, cfg in robots.items() if cfg["leader"] is not None]


def _plans(run_dir: Path, robot: str) -> list[list[dict[str, str]]]:
    """``plans/<robot>.csv`` as one list of rows per published trajectory (``k`` = 0 opens
    one); empty for a folder without ``plans/``."""
    path = run_dir / "plans" / f"{robot}.csv"
    plans: list[list[dict[str, str]]] = []
    for row in _rows(path) if path.exists() else []:
        if row["k"] == "0":
            plans.append([])
        plans[-1].append(row)
    return plans


def _expected_counts(run_dir: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    world = _rows(run_dir / "world.csv")
    for r in _robots(run_dir):
        ticks = _rows(run_dir / "ticks" / f"{r}.csv")
        counts[f"/{r}/odom"] = counts[f"/{r}/cmd_vel"] = len(ticks)
        if (run_dir / "plans").is_dir():
            counts[f"/{r}/plan"] = len(_plans(run_dir, r))
        counts[f"/{r}/local_clock"] = len(ticks)
        counts[f"/{r}/formation_error"] = sum(1 for t in ticks if t["e_x"] != "")
    for f in _followers(run_dir):
        counts[f"/{f}/formation_error_m"] = len(world)
    counts["/tf"] = counts["/slots"] = len(world)
    counts["/trails"] = len(world) - 1
    counts["/obstacles"] = 1
    counts["/events"] = sum(1 for line in (run_dir / "events.jsonl").open() if line.strip())
    return counts


# ---- the two readers -------------------------------------------------------------------


def _via_rosbags(bag_dir: Path) -> Iterator[tuple[str, str, int, Any]]:
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag_dir) as bag:
        for conn, log_ns, raw in bag.messages():
            yield conn.topic, conn.msgtype, log_ns, store.deserialize_cdr(raw, conn.msgtype)


def _via_mcap(path: Path) -> Iterator[tuple[str, str, int, Any]]:
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            yield channel.topic, schema.name, message.log_time, decoded


# ---- the comparison, the same for both -------------------------------------------------


def _stamp_ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _quat_matches(q: Any, theta_cell: str) -> None:
    th = float(theta_cell)
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, math.sin(th / 2), math.cos(th / 2))


def _check_bag(run_dir: Path, messages: Iterator[tuple[str, str, int, Any]]) -> None:
    by_topic: dict[str, list[tuple[str, int, Any]]] = defaultdict(list)
    last_ns = -1
    for topic, msgtype, log_ns, msg in messages:
        assert log_ns >= last_ns, f"{topic}: log times go back"
        last_ns = log_ns
        by_topic[topic].append((msgtype, log_ns, msg))
    counts = {t: len(v) for t, v in by_topic.items()}
    assert counts == {t: n for t, n in _expected_counts(run_dir).items() if n}

    for r in _robots(run_dir):
        ticks = _rows(run_dir / "ticks" / f"{r}.csv")
        for row, (typ, log_ns, m) in zip(ticks, by_topic[f"/{r}/odom"], strict=True):
            assert typ == "nav_msgs/msg/Odometry"
            assert log_ns == _stamp_ns(m.header.stamp) == _ns(row["t_true_s"])
            assert (m.header.frame_id, m.child_frame_id) == ("world", f"{r}/base_link")
            p = m.pose.pose
            assert (p.position.x, p.position.y) == (float(row["x"]), float(row["y"]))
            _quat_matches(p.orientation, row["theta"])
            assert m.twist.twist.linear.x == float(row["v_cmd"])
            assert m.twist.twist.angular.z == float(row["w_cmd"])
        for row, (typ, log_ns, m) in zip(ticks, by_topic[f"/{r}/cmd_vel"], strict=True):
            assert typ == "geometry_msgs/msg/Twist" and log_ns == _ns(row["t_true_s"])
            assert (m.linear.x, m.angular.z) == (float(row["v_cmd"]), float(row["w_cmd"]))
        for row, (typ, log_ns, m) in zip(ticks, by_topic[f"/{r}/local_clock"], strict=True):
            assert typ == "sensor_msgs/msg/TimeReference" and m.source == r
            assert log_ns == _stamp_ns(m.header.stamp) == _ns(row["t_true_s"])
            assert _stamp_ns(m.time_ref) == _ns(row["t_local_s"])
            assert 0 <= m.time_ref.nanosec < 1_000_000_000
        with_error = [t for t in ticks if t["e_x"] != ""]
        for row, (typ, log_ns, m) in zip(
            with_error, by_topic[f"/{r}/formation_error"], strict=True
        ):
            assert typ == "geometry_msgs/msg/Vector3Stamped"
            assert log_ns == _stamp_ns(m.header.stamp) == _ns(row["t_true_s"])
            assert m.header.frame_id == f"{r}/base_link"
            v = m.vector
            assert (v.x, v.y, v.z) == tuple(float(row[c]) for c in ("e_x", "e_y", "e_theta"))
        period_ns = _ns(json.loads((run_dir / "scenario.json").read_text())["period_s"])
        for plan, (typ, log_ns, m) in zip(_plans(run_dir, r), by_topic[f"/{r}/plan"], strict=True):
            assert typ == "nav_msgs/msg/Path" and m.header.frame_id == "world"
            assert log_ns == _stamp_ns(m.header.stamp) == _ns(plan[0]["t_true_s"])
            assert len(m.poses) == len(plan)
            for k, (row, ps) in enumerate(zip(plan, m.poses, strict=True)):
                assert row["k"] == str(k) and ps.header.frame_id == "world"
                assert _stamp_ns(ps.header.stamp) == log_ns + k * period_ns
                p = ps.pose
                assert (p.position.x, p.position.y) == (float(row["x"]), float(row["y"]))
                _quat_matches(p.orientation, row["theta"])

    world = _rows(run_dir / "world.csv")
    robots = _robots(run_dir)
    for row, (typ, log_ns, m) in zip(world, by_topic["/tf"], strict=True):
        assert typ == "tf2_msgs/msg/TFMessage" and log_ns == _ns(row["t_s"])
        assert [tf.child_frame_id for tf in m.transforms] == [f"{r}/base_link" for r in robots]
        for r, tf in zip(robots, m.transforms, strict=True):
            assert tf.header.frame_id == "world" and _stamp_ns(tf.header.stamp) == log_ns
            tr = tf.transform.translation
            assert (tr.x, tr.y, tr.z) == (float(row[f"{r}_x"]), float(row[f"{r}_y"]), 0.0)
            _quat_matches(tf.transform.rotation, row[f"{r}_theta"])
    followers = _followers(run_dir)
    for f in followers:
        for row, (typ, log_ns, m) in zip(world, by_topic[f"/{f}/formation_error_m"], strict=True):
            assert typ == "std_msgs/msg/Float64" and log_ns == _ns(row["t_s"])
            assert m.data == float(row[f"{f}_formation_error_m"])
    # a slot marker is the follower's eq. 5 slot: its distance to the follower is the
    # world's formation error (computed by the world, not by the exporter)
    for row, (_, log_ns, m) in zip(world, by_topic["/slots"], strict=True):
        assert log_ns == _ns(row["t_s"]) and len(m.markers) == len(followers)
        for f, mk in zip(followers, m.markers, strict=True):
            d = math.hypot(
                mk.pose.position.x - float(row[f"{f}_x"]), mk.pose.position.y - float(row[f"{f}_y"])
            )
            assert d == pytest.approx(float(row[f"{f}_formation_error_m"]), abs=1e-9)
    for k, (_, log_ns, m) in enumerate(by_topic["/trails"], start=1):
        assert log_ns == _ns(world[k]["t_s"])
        for r, mk in zip(robots, m.markers, strict=True):
            ends = [(p.x, p.y) for p in mk.points]
            assert ends == [
                (float(world[i][f"{r}_x"]), float(world[i][f"{r}_y"])) for i in (k - 1, k)
            ]
    ((_, _, obstacles),) = by_topic["/obstacles"]
    (mk,) = obstacles.markers
    assert (mk.pose.position.x, mk.pose.position.y) == (OBSTACLE["x_m"], OBSTACLE["y_m"])
    assert mk.scale.x == 2 * OBSTACLE["radius_m"]
    events = [json.loads(x) for x in (run_dir / "events.jsonl").open() if x.strip()]
    assert len(events) >= 2  # f1's and f3's syn points at least
    assert [json.loads(m.data) for _, _, m in by_topic["/events"]] == events
    assert [ns for _, ns, _ in by_topic["/events"]] == [round(e["t_s"] * 1e9) for e in events]


def test_rosbags_reads_the_bag_back_message_for_message(run_dir: Path, bag_dir: Path) -> None:
    assert all(len(_plans(run_dir, r)) > 50 for r in _robots(run_dir))  # 10 s at δ = 0.1 s
    _check_bag(run_dir, _via_rosbags(bag_dir))


def test_a_run_folder_without_plans_exports_the_rest_and_says_so(
    run_dir: Path, tmp_path: Path
) -> None:
    bare = tmp_path / "run"  # as `up` writes it: no plans/
    shutil.copytree(run_dir, bare, ignore=shutil.ignore_patterns("plans"))
    res = _export(str(bare), "--format", "mcap", "--out", str(tmp_path / "run.mcap"))
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 2 and lines[1] == (
        f"export: no /<robot>/plan topics: {bare} has no plans/ "
        "(only `synform sim --out` writes them)"
    ), res.output
    _check_bag(bare, _via_mcap(tmp_path / "run.mcap"))  # every other topic, counts exact


def test_mcap_ros2_decodes_the_bag_from_its_own_schemas(run_dir: Path, bag_dir: Path) -> None:
    (mcap_in_bag,) = bag_dir.glob("*.mcap")
    _check_bag(run_dir, _via_mcap(mcap_in_bag))


def test_the_single_mcap_file_holds_the_same_messages(run_dir: Path, mcap_file: Path) -> None:
    _check_bag(run_dir, _via_mcap(mcap_file))
    assert list(mcap_file.parent.glob("tmp*")) == []  # its temporary bag folder is gone


def test_the_bag_folder_is_what_ros2_bag_record_writes(run_dir: Path, bag_dir: Path) -> None:
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    (path,) = meta["relative_file_paths"]
    assert (bag_dir / path).is_file() and path.endswith(".mcap")
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == _expected_counts(run_dir)
    serialization = {
        t["topic_metadata"]["serialization_format"] for t in meta["topics_with_message_count"]
    }
    assert serialization == {"cdr"}


# ---- bad input ---------------------------------------------------------------------------


def _one_line_error(res: Any) -> str:
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synform: error: "), res.output
    return lines[0]


def test_an_incomplete_run_folder_is_named_in_one_line(run_dir: Path, tmp_path: Path) -> None:
    broken = tmp_path / "run"
    shutil.copytree(run_dir, broken)
    (broken / "world.csv").unlink()
    line = _one_line_error(_export(str(broken), "--out", str(tmp_path / "bag")))
    assert f"{broken / 'world.csv'}: missing" in line
    assert not (tmp_path / "bag").exists()


def test_a_run_folder_of_another_version_is_named_in_one_line(
    run_dir: Path, tmp_path: Path
) -> None:
    other = tmp_path / "run"
    shutil.copytree(run_dir, other)
    scn = json.loads((other / "scenario.json").read_text())
    scn["formation_v2"] = {"rigid": True}  # a field this version does not know
    (other / "scenario.json").write_text(json.dumps(scn))
    line = _one_line_error(_export(str(other), "--format", "mcap", "--out", str(tmp_path / "x")))
    assert f"{other / 'scenario.json'}: " in line and "formation_v2" in line
    ticks = (other / "ticks" / "f1.csv").read_text().replace("t_local_s", "t_clock_s", 1)
    (other / "scenario.json").write_text(
        json.dumps({k: v for k, v in scn.items() if k != "formation_v2"})
    )
    (other / "ticks" / "f1.csv").write_text(ticks)
    line = _one_line_error(_export(str(other), "--out", str(tmp_path / "bag")))
    assert f"{other / 'ticks' / 'f1.csv'}: missing column 't_local_s'" in line


@pytest.mark.parametrize("fmt", ["rosbag2", "mcap"])
def test_an_existing_output_is_refused_unless_forced(
    run_dir: Path, tmp_path: Path, fmt: str
) -> None:
    out = tmp_path / "out"
    if fmt == "rosbag2":
        out.mkdir()
        (out / "keep.txt").write_text("mine")
    else:
        out.write_text("mine")
    line = _one_line_error(_export(str(run_dir), "--format", fmt, "--out", str(out)))
    assert f"{out}: already exists (pass --force to replace it)" in line
    assert (out / "keep.txt" if fmt == "rosbag2" else out).read_text() == "mine"
    res = _export(str(run_dir), "--format", fmt, "--out", str(out), "--force")
    assert res.exit_code == 0, res.output
    assert (out / "metadata.yaml").is_file() if fmt == "rosbag2" else out.stat().st_size > 1000


def test_without_the_ros2_extra_export_says_what_to_install(run_dir: Path) -> None:
    script = (
        "import sys; sys.modules['rosbags'] = None\n"
        "from synform.cli.main import main\n"
        "sys.argv = ['synform', 'export', sys.argv[1], '--out', sys.argv[2]]\n"
        "main()\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", script, str(run_dir), str(run_dir.parent / "never")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 1 and res.stderr.strip().splitlines() == [
        "synform: error: rosbags is not installed: pip install 'synform[ros2]'"
    ], res.stderr


def test_the_foxglove_layout_shows_topics_an_export_of_default_has() -> None:
    from synform.ros2.run_topics import scenario_topics

    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    shown = set(panels["3D!map"]["topics"])
    for panel in panels.values():
        shown |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
        shown |= {panel["topicPath"]} if "topicPath" in panel else set()
    default = load_scenario(resolve_scenario("default"), [])
    exported = {t.name for t in scenario_topics(default, plans=True)}  # `sim --out` has plans/
    assert shown <= exported and len(shown) >= 20, shown - exported
    placed = json.dumps(layout["layout"])
    assert all(f'"{panel_id}"' in placed for panel_id in panels)  # every panel is on screen
