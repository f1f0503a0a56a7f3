"""`synform monitor` as a process: garbage on its keys is counted, never fatal; a stop
signal closes a complete recording; ``--web`` serves on loopback only."""

from __future__ import annotations

import signal
import time
import urllib.request
from pathlib import Path

import msgpack
from rrd import read_rrd
from runtime_procs import Lines, synform

from synform import wire
from synform.messages import PoseMsg, Telemetry
from synform.runtime.transport import Bus, free_endpoint

LIGHT = True  # a router and a process or two, no fleet: no lane (conftest)

SCENARIO = "paper_4_1_line"


def _telemetry(robot: str, step: int, v_mps: float) -> Telemetry:
    return Telemetry(
        robot=robot, epoch=1, step=step, pid=1, t_local_s=5.0 + 0.1 * step, action="control",
        status="fresh", error=(0.1, 0.2, 0.3), command=(v_mps, 0.0), seq_used=step,
        ahead_steps=0.0, idx=None, syn_point=False, solve_ms=0.5, jitter_ms=0.0,
        pose_rtt_ms=0.4, tick_ms=1.0, deadline_misses=0, skipped_ticks=0, counters={},
        cpu_s=0.1, rss_mb=50.0,
    )  # fmt: skip


def _start(procs, endpoint: str, *args: str):
    em = procs.start(synform("emulator", "--scenario", SCENARIO, "--listen", endpoint))
    mon = procs.start(synform("monitor", "--connect", endpoint, *args))
    err = Lines(mon.stderr)
    err.wait_for("synform monitor: watching", timeout_s=30)
    return em, mon, err


def test_garbage_is_counted_and_the_recording_closes_on_sigint(procs, tmp_path: Path) -> None:
    endpoint, rrd = free_endpoint(), tmp_path / "m.rrd"
    em, mon, err = _start(procs, endpoint, "--save", str(rrd))
    fleet = wire.DEFAULT_FLEET
    nan_tel = msgpack.packb({**msgpack.unpackb(wire.encode_telemetry(_telemetry("f1", 1, 0.5))),
                             "vel": float("nan")})  # fmt: skip
    with Bus.client([endpoint]) as bus:
        time.sleep(0.5)  # the router learns the monitor's subscriptions
        garbage = [
            (wire.key_pose(fleet, "f1"), b"\xc1not msgpack"),
            (wire.key_pose(fleet, "f1"), wire.encode_pose(PoseMsg("f2", 0.0, 0.0, 0.0, 1.0))),
            (wire.key_pose(fleet, "ghost"), wire.encode_pose(PoseMsg("ghost", 0, 0, 0, 1.0))),
            (wire.key_telemetry(fleet, "f1"), msgpack.packb({"v": 1, "kind": "telemetry"})),
            (wire.key_telemetry(fleet, "f1"), nan_tel),
            (wire.key_telemetry(fleet, "f2"), wire.encode_telemetry(_telemetry("f1", 1, 0.5))),
            (wire.key_emulator_stats(fleet), b"\x00" * 70_000),
            (wire.key_rx(fleet, "f1", "leader"), b"never sent"),
        ]
        for key, payload in garbage:
            bus.publisher(key).put(payload)
        for rid in ("leader", "f1", "f2"):
            bus.publisher(wire.key_pose(fleet, rid)).put(
                wire.encode_pose(PoseMsg(rid, 1.0, 2.0, 0.0, 1.0))
            )
        bus.publisher(wire.key_telemetry(fleet, "f1")).put(
            wire.encode_telemetry(_telemetry("f1", 7, 0.75))
        )
        time.sleep(1.0)
    assert mon.poll() is None, "the monitor survives garbage"
    mon.send_signal(signal.SIGINT)
    assert mon.wait(timeout=20) == 0
    summary = err.wait_for("synform monitor: received", timeout_s=5)
    for reason in ("pose_malformed 1", "pose_wrong_robot 2", "telemetry_malformed 2",
                   "telemetry_wrong_robot 1", "stats_malformed 1"):  # fmt: skip
        assert reason in summary, summary
    cols = read_rrd(rrd)  # complete: readable to the end
    assert [s[0] for s in cols["/series/v_mps/f1"]["Scalars:scalars"]] == [0.75]
    assert cols["/series/v_mps/f1"]["local/f1"] == [5.7]
    assert [o[0] for o in cols["/map/robots/f1"]["Arrows2D:origins"]] == [[1.0, 2.0]]
    em.send_signal(signal.SIGTERM)
    assert em.wait(timeout=20) == 0
    assert procs.leftovers() == []


def test_web_viewer_is_served_on_loopback_and_stops_with_the_monitor(procs) -> None:
    endpoint = free_endpoint()
    em, mon, _ = _start(procs, endpoint, "--web")
    out = Lines(mon.stdout)
    url = out.wait_for("web viewer: ", timeout_s=5).split("web viewer: ", 1)[1].strip()
    assert url.startswith("http://127.0.0.1:") and "rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in url
    with urllib.request.urlopen(url, timeout=10) as page:
        assert page.status == 200 and b"<html" in page.read().lower()
    mon.send_signal(signal.SIGTERM)
    assert mon.wait(timeout=20) == 0
    em.send_signal(signal.SIGTERM)
    assert em.wait(timeout=20) == 0
    assert procs.leftovers() == [], "the web viewer server went with the monitor"
