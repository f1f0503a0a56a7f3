"""`synform up` end to end: paper §4.3 (every follower on the offset envelope,
configs/paper_4_3_envelope.toml) as seven real processes over a real router (and as eight
over a mesh of two emulator shards, `--emulators 2`: the same tolerances hold), compared
with `synform sim` on the same scenario and seed.

Why the envelope: under Alg. 3 a follower controls only after its first syn point, a
random instant (1/K² per instant, K = 11 here): a run long enough for every follower to
have one with probability ≥ 1 − 1e-4 is 127 s (tests/syn_bounds.py), and a few-ms timing
slip in the real-time shell makes the syn points a different draw from the sim's. The
envelope controls from the first messages (the bounds' safe end) and needs no lucky
instant, so its settle time is set by geometry: 13.2-13.6 s in the sim over seeds 1-24
(`synform sim paper_4_3_envelope --set seed=S --set duration_s=30`). Alg. 3 through `up`,
with its derived bounds, is tests/test_runtime_chaos_up.py.

Tolerances, and why. With whole-period delays drawn from the same seeded link models,
both shells see the same delay sequence; they differ only in real-time effects: a pose is
0.3-3 ms old when used, a command acts 1-3 ms after its sampling instant, and a delivery
lands within a few ms of its intended time, which can move a message across a sampling
instant and so shift a syn point (and a settle time) by whole periods. So we compare what
those effects cannot change by more than millimetres:
* every follower settles within the run, and synchronizes, in both shells;
* the steady-state RMS formation error per follower agrees within 0.02 m (it is set by
  the controller's optimum for the rotating formation, 0.10-0.15 m; timing shifts of a
  few ms at 1.5 m/s move a robot by < 5 mm) in a run that met every instant and kept its
  sampling phases (`on_time`), and is under the settle threshold in any run;
* the leader's final true position agrees within 0.05 m (it follows its virtual leader
  open loop for the whole run, so only start-up and command latency can move it: ~5 mm);
* the velocity-smoothness bound of the controller holds through the wire (|Δv|/δ ≤ a_max).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from doc_keys import check_metrics_keys
from runtime_procs import run_verdict, synform

from synform.observe.run_folder import read_world, write_run
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import simulate

pytestmark = pytest.mark.realtime
LONG_RUN_S = 115  # about how long this module runs: the longest start first (conftest)

SCENARIO = "paper_4_3_envelope"
DURATION_S = 30.0  # settled by 13.6 s, then the 10 s steady-state window


PHASE_KEPT_MS = 10.0  # a sampling phase this far off moves a robot at 1.5 m/s by 15 mm


def on_time(metrics: dict) -> bool:
    """Whether every robot of a run met every sampling instant with its pose, and every
    follower kept its sampling phase once settled. The millimetre tolerances need both: an
    instant missed or without its pose (a loaded machine) moves a robot by up to v·δ before
    the next one corrects it; and a follower whose phase slipped (its offset envelope moved
    by transport latency beyond the links' own, under load: seen, p90 45 ms against the
    usual 3-5 ms) is off its slot by v times the slip while it lasts. A run with either is
    held to the settle threshold alone."""
    return all(
        misses == 0 and not pose_timeouts and (phase_p90_ms or 0.0) <= PHASE_KEPT_MS
        for misses, pose_timeouts, phase_p90_ms in _timing(metrics).values()
    )


def _timing(metrics: dict) -> dict:
    """Per robot: (deadline misses, pose timeouts, phase error p90 in ms once settled), what
    :func:`on_time` judges (and a failure's message)."""
    return {
        rid: (m["deadline_misses"], m["counters"].get("pose_timeouts"),
              m.get("phase_error_ms_p90_after_10s"))
        for rid, m in metrics["robots"].items()
    }  # fmt: skip


@pytest.mark.parametrize("emulators", [1, 2])
def test_paper_4_3_through_up_settles_and_agrees_with_sim(
    procs, tmp_path: Path, emulators: int
) -> None:
    out = tmp_path / "run"
    up = procs.start(
        synform("up", SCENARIO, "--duration", str(DURATION_S), "--listen", free_endpoint(),
                "--json", str(tmp_path / "m.json"), "--out", str(out), "--quiet",
                "--emulators", str(emulators))
    )  # fmt: skip
    stdout, stderr = up.communicate(timeout=180)
    assert up.returncode == 0, stderr
    assert procs.leftovers() == []
    got = json.loads((tmp_path / "m.json").read_text())
    scn = load_scenario(resolve_scenario(SCENARIO), [f"duration_s={DURATION_S}"])
    res = simulate(scn)
    ref = res.metrics
    write_run(tmp_path / "sim", scn, ref, res.ticks, res.samples, res.events)

    assert got["shell"] == "up" and ref["shell"] == "sim"
    assert got["seed"] == ref["seed"] and got["duration_s"] == ref["duration_s"]
    shards = ["emulator"] if emulators == 1 else [f"emulator-{i + 1}" for i in range(emulators)]
    assert set(got["processes"]) == {*shards, "world", *scn.robots}
    assert len(set(got["processes"].values())) == 6 + emulators  # distinct OS processes
    # docs/metrics.md lists what the world of a (sharded) run emits; up's own `teardown`
    # is docs/reliability.md's.
    check_metrics_keys({k: v for k, v in got.items() if k != "teardown"}, "up")
    assert got["all_settled"] and ref["all_settled"], got["robots"]
    a_max = scn.controller.a_v_max_mps2
    for rid, m in got["robots"].items():
        r = ref["robots"][rid]
        assert m["max_abs_dv_dt"] <= a_max + 1e-6 and r["max_abs_dv_dt"] <= a_max + 1e-6
        assert m["ticks"] > 0.9 * DURATION_S / scn.period_s
        if m["leader"] is None:
            continue
        assert m["sync_time_s"] is not None and r["sync_time_s"] is not None
        if on_time(got):
            assert m["steady_rms_m"] == pytest.approx(r["steady_rms_m"], abs=0.02), rid
        assert m["steady_rms_m"] < scn.settle_threshold_m, (rid, _timing(got), run_verdict(got))
    w_up, w_sim = read_world(out), read_world(tmp_path / "sim")
    for c in ("leader_x", "leader_y"):
        assert w_up[c][-1] == pytest.approx(w_sim[c][-1], abs=0.05)
    assert "formation settled at" in stdout and "processes" in stdout
    for rid in scn.robots:
        assert (out / "ticks" / f"{rid}.csv").exists() and (out / "logs" / f"{rid}.log").exists()


# Not modelled by the timing term below (command latency, the world's pose timing): the
# measured steady errors were 0.3-2 mm *below* sim + timing term (two runs, one beside two
# other fleets), so a margin of 5 mm is generous.
CURVE_MARGIN_M = 0.005
CURVE = [
    *(f"robots.{f}.delay_mode=envelope" for f in ("f1", "f2", "f3", "f4")),
    "robots.leader.reference.v_mps=1.0",
    "robots.leader.reference.w_radps=0.25",
]


def test_the_slot_reference_holds_every_slot_on_a_curve_through_up(procs, tmp_path: Path) -> None:
    # The default (slot reference) on a 4 m circle: zero steady error in the sim; through up
    # the same real-time effects as above leave millimetres (docs/control.md).
    duration_s = 40.0  # the sim settles at 15.1 s; the steady window is the last 10 s
    sets = [arg for s in CURVE for arg in ("--set", s)]
    up = procs.start(
        synform("up", "default", "--duration", str(duration_s), *sets, "--listen",
                free_endpoint(), "--json", str(tmp_path / "m.json"), "--out",
                str(tmp_path / "run"), "--quiet")
    )  # fmt: skip
    _, stderr = up.communicate(timeout=180)
    assert up.returncode == 0, stderr
    got = json.loads((tmp_path / "m.json").read_text())
    scn = load_scenario(resolve_scenario("default"), [*CURVE, f"duration_s={duration_s}"])
    ref = simulate(scn).metrics
    # A follower sampling φ away from its leader's instant tracks the slot where it was (or
    # will be) φ away: off by its speed times φ. So, by the triangle inequality for RMS,
    # its steady RMS through up is at most the sim's (whose phase error is ~0) plus the
    # RMS of v·φ over the same window, measured in this run's ticks: a bound that holds
    # whatever phase errors the run's load made, not one drawn from them. On time only:
    # a missed instant or pose moves a robot by up to v·δ (then the settle threshold).
    steady_from_s = duration_s - scn.steady_window_s
    for rid, m in got["robots"].items():
        if m["leader"] is None:
            continue
        assert ref["robots"][rid]["steady_rms_m"] <= 0.02, rid
        if on_time(got):
            timing_m = _phase_error_rms_m(tmp_path / "run", rid, steady_from_s)
            bound = ref["robots"][rid]["steady_rms_m"] + timing_m + CURVE_MARGIN_M
        else:
            bound = scn.settle_threshold_m
        assert m["steady_rms_m"] <= bound, (rid, bound, run_verdict(got))


def _phase_error_rms_m(run: Path, rid: str, from_s: float) -> float:
    """RMS of speed × phase error over ``rid``'s ticks from true time ``from_s`` on."""
    with (run / "ticks" / f"{rid}.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["t_true_s"]) >= from_s]
    terms = [float(r["v_cmd"]) * float(r["phase_error_s"]) for r in rows if r["phase_error_s"]]
    assert terms, rid
    return math.sqrt(sum(t * t for t in terms) / len(terms))
