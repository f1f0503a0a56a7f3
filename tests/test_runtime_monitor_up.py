"""`synform up --record`: the monitor's recording of a real run holds every robot's
entities with the run's own numbers (the world's run folder is the reference).

Tolerances, and why. The monitor stamps telemetry with the true time it arrived (the
world's true time of the tick is when its command arrived): they differ by the report's
trip and by how late the monitor got to it, milliseconds, but under the suite's load now
and then more than two periods (a 0.2 s bound on every sample failed once in five runs).
No distribution bounds a process's scheduling, and the check only guards against a wrong
clock (its own monotonic time, the wall clock: seconds off), so their median difference
must be within 0.2 s (two periods). Values are
matched on each robot's own clock, which travels in the payload: exactly. The world's
poses are published between its sample grid's points, so they are compared with the pose
the world held then, rebuilt exactly from the ticks (each command's true time, the pose
there and the command held until the next): to 1e-5 m, as Rerun keeps positions in float32
(half an ulp below 32 m is 1.9e-6 m), and the errors to 1e-6 m (time in whole ns). Link
delays are set to 0.3 s (0.4 s on leader->f1 during a fault window); the monitor sees
both sides of the emulator within a few ms (tens under load), so the delay series is
compared by its median, to half the gap between the two delays.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rrd import read_rrd
from runtime_procs import Procs, synform

from synform.observe.run_folder import read_world
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.formation import formation_error_m
from synform.sim_world.unicycle import step_pose

pytestmark = pytest.mark.realtime
LONG_RUN_S = 10  # about how long this module runs: the longest start first (conftest)

DELAY_S, FAULT_DELAY_S, FAULT_AT_S, FAULT_FOR_S = 0.3, 0.4, 2.0, 1.5
SETS = [
    "network.dmax_s=0.5",
    f"network.delay.delay_s={DELAY_S}",
    f'network.faults=[{{match="leader->f1", at_s={FAULT_AT_S}, for_s={FAULT_FOR_S}, '
    f'delay={{dist="constant", delay_s={FAULT_DELAY_S}}}}}]',
]
ROBOTS, LINKS = ("leader", "f1", "f2"), (("leader", "f1"), ("leader", "f2"))


def _ticks(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("up")
    p = Procs()
    try:
        sets = [a for s in SETS for a in ("--set", s)]
        up = p.start(
            synform("up", "paper_4_1_line", "--duration", "6", "--listen", free_endpoint(),
                    "--out", str(tmp / "run"), "--record", str(tmp / "run.rrd"), "--quiet",
                    *sets)
        )  # fmt: skip
        _, stderr = up.communicate(timeout=120)
        assert up.returncode == 0, stderr
        assert p.leftovers() == []
    finally:
        p.cleanup()
    return tmp / "run", tmp / "run.rrd"


def test_every_robot_and_link_has_its_entities(run) -> None:
    out, rrd = run
    cols = read_rrd(rrd)
    for rid in ROBOTS:
        for ent in ("map/robots", "map/trails", "series/v_mps", "series/w_radps"):
            assert f"/{ent}/{rid}" in cols, f"{ent}/{rid}"
    for _, f in LINKS:
        for ent in ("map/slots", "map/links", "series/formation_error_m", "series/tracking",
                    "series/sync/offset_steps", "sync/state"):  # fmt: skip
            assert f"/{ent}/{f}" in cols, f"{ent}/{f}"
    for s, r in LINKS:
        assert f"/series/network/delay_ms/{s}/{r}" in cols
        assert f"/series/network/delivered/{s}/{r}" in cols
    assert rr.chunk.RrdReader(rrd).blueprints(), "the blueprint travels with the recording"
    log = " ".join(t[0] for t in cols["/log"]["TextLog:text"])
    assert "fault_start (fault=0, match=leader->f1" in log and "fault_end (fault=0" in log
    assert "f1: leader estimate waiting -> fresh" in log
    assert "monitor.log" in {p.name for p in (out / "logs").iterdir()}


def _on_local_clock(ent: dict, rid: str, rows: list[dict], column: str) -> list:
    """``column`` of ``ent`` at each row's local time (Rerun keeps time in whole ns)."""
    local = np.asarray(ent[f"local/{rid}"])
    out = []
    for row in rows:
        t = float(row["t_local_s"])
        k = int(np.argmin(np.abs(local - t)))
        assert abs(local[k] - t) <= 1e-6, f"{rid}: no entry at local time {t}"
        out.append(ent[column][k])
    return out


def test_series_match_the_ticks_on_each_robots_own_clock(run) -> None:
    out, rrd = run
    cols = read_rrd(rrd)
    for rid in ROBOTS:
        rows = _ticks(out / "ticks" / f"{rid}.csv")
        assert len(rows) > 50
        v = cols[f"/series/v_mps/{rid}"]
        got = _on_local_clock(v, rid, rows, "Scalars:scalars")
        assert [g[0] for g in got] == [float(r["v_cmd"]) for r in rows]
        t_true = _on_local_clock(v, rid, rows, "true_time")
        late_s = np.asarray(t_true) - [float(r["t_true_s"]) for r in rows]
        assert abs(np.median(late_s)) < 0.2, (rid, late_s)
        w = cols[f"/series/w_radps/{rid}"]
        got = _on_local_clock(w, rid, rows, "Scalars:scalars")
        assert [g[0] for g in got] == [float(r["w_cmd"]) for r in rows]
    for _, f in LINKS:
        rows = [r for r in _ticks(out / "ticks" / f"{f}.csv") if r["e_x"]]
        assert rows
        got = _on_local_clock(cols[f"/series/tracking/{f}"], f, rows, "Scalars:scalars")
        assert got == [[float(r[k]) for k in ("e_x", "e_y", "e_theta")] for r in rows]


class _TrueTrack:
    """One robot's true pose at any time of the run, from its tick rows: the world moves
    it with each command, from the command's true time, until the next (no watchdog)."""

    def __init__(self, rows: list[dict]) -> None:
        rows = sorted(rows, key=lambda r: float(r["t_true_s"]))
        self.t = np.array([float(r["t_true_s"]) for r in rows])
        self.held = [
            tuple(float(r[k]) for k in ("x", "y", "theta", "v_cmd", "w_cmd")) for r in rows
        ]

    def pose(self, t_s: float) -> tuple[float, float, float]:
        k = int(np.searchsorted(self.t, t_s, side="right")) - 1
        assert k >= 0, f"a pose at {t_s} before the robot's first command"
        x, y, th, v, w = self.held[k]
        return step_pose(x, y, th, v, w, t_s - self.t[k])


def test_map_and_formation_error_follow_the_worlds_ground_truth(run) -> None:
    out, rrd = run
    cols = read_rrd(rrd)
    events = (out / "events.jsonl").read_text()
    assert "watchdog_stop" not in events, "the tracks below hold only commanded motion"
    t_end = read_world(out)["t_s"][-1]
    scn = scenario_from_dict(json.loads((out / "scenario.json").read_text()))
    track = {rid: _TrueTrack(_ticks(out / "ticks" / f"{rid}.csv")) for rid in ROBOTS}
    first = max(tr.t[0] for tr in track.values())
    for rid in ROBOTS:
        ent = cols[f"/map/robots/{rid}"]
        t = np.asarray(ent["true_time"])
        inside = (t >= first) & (t <= t_end)
        assert inside.sum() >= 55  # a pose sample every period
        xy = np.array([o[0] for o in ent["Arrows2D:origins"]])[inside]
        want = np.array([track[rid].pose(ti)[:2] for ti in t[inside]])
        assert np.allclose(xy, want, rtol=0, atol=1e-5), rid
    for s, f in LINKS:
        fe = cols[f"/series/formation_error_m/{f}"]
        t = np.asarray(fe["true_time"])
        inside = (t >= first) & (t <= t_end)
        got = np.array([v[0] for v in fe["Scalars:scalars"]])[inside]
        slot = scn.robots[f]
        want = [
            formation_error_m(track[f].pose(ti)[:2], track[s].pose(ti), slot.rho_m, slot.phi_rad)
            for ti in t[inside]
        ]
        assert np.allclose(got, want, rtol=0, atol=1e-6), f


def test_link_delays_are_the_configured_ones(run) -> None:
    _, rrd = run
    cols = read_rrd(rrd)
    for s, r in LINKS:
        d = cols[f"/series/network/delay_ms/{s}/{r}"]
        t = np.asarray(d["true_time"])
        ms = np.array([v[0] for v in d["Scalars:scalars"]])
        assert len(ms) > 40
        # Sent inside the fault window (arrives DELAY later) or outside it, with a margin.
        sent = t - ms / 1e3
        in_fault = (sent > FAULT_AT_S + 0.05) & (sent < FAULT_AT_S + FAULT_FOR_S - 0.05)
        outside = (sent < FAULT_AT_S - 0.05) | (sent > FAULT_AT_S + FAULT_FOR_S + 0.05)
        want_fault = FAULT_DELAY_S if (s, r) == ("leader", "f1") else DELAY_S
        assert in_fault.any(), (s, r)
        for seen, want in ((ms[outside], DELAY_S), (ms[in_fault], want_fault)):
            _assert_delays(seen, want * 1e3, (s, r))


def _assert_delays(seen_ms: np.ndarray, want_ms: float, link: tuple[str, str]) -> None:
    """The series shows the configured delay, told apart from the other one: its median
    within half their gap. A sample is two arrival stamps at the monitor, each late by the
    monitor's own scheduling, which has no distribution to bound it by; the matching itself
    is tested exactly (test_observe_monitor_core.py), so this only needs to tell 0.3 s from
    0.4 s: half the samples would have to be 50 ms off."""
    half_gap_ms = abs(FAULT_DELAY_S - DELAY_S) * 1e3 / 2
    assert np.median(np.abs(seen_ms - want_ms)) < half_gap_ms, (link, seen_ms)
