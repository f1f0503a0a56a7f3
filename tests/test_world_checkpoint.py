"""A world checkpoint (``sim_world.checkpoint``) round-trips exactly, a world restored from
one continues exactly as one that never stopped, a world back from an outage brakes every
robot in between, and a checkpoint that cannot be resumed is refused naming why."""

from __future__ import annotations

import itertools
import math

import msgpack
import pytest

from synform import assembly
from synform.messages import CommandMsg, Telemetry
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.checkpoint import CheckpointError, checkpoint, restore
from synform.sim_world.ground_truth import GroundTruth
from synform.sim_world.metrics import run_metrics
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.watchdog import Watchdog

SPEC: RunSpec = assembly.run_spec(load_scenario(resolve_scenario("chaos_trio")))
ROBOTS = tuple(SPEC.order())
PERIOD = SPEC.period_s
SCN_ID = "chaos_trio@test"
LOST = range(30, 45)  # periods in which f2's agent is gone; it returns with a new epoch


def _telemetry(rid: str, epoch: int, step: int, v: float, w: float) -> Telemetry:
    return Telemetry(
        robot=rid, epoch=epoch, step=step, pid=100, t_local_s=step * PERIOD + 0.5,
        action="control", status="fresh" if rid != "leader" else "",
        error=(0.01 * step, -0.02, 0.003) if rid != "leader" else None, command=(v, w),
        seq_used=step - 2 if rid != "leader" else None,
        ahead_steps=2.0 if rid != "leader" else None, idx=step % 5, syn_point=step % 11 == 0,
        solve_ms=0.3, jitter_ms=0.1, pose_rtt_ms=None, tick_ms=1.2, deadline_misses=0,
        skipped_ticks=0, counters={"fresh": step}, cpu_s=0.1 * step, rss_mb=80.0,
    )  # fmt: skip


def drive(gt: GroundTruth, dog: Watchdog, k0: int, k1: int) -> None:
    """Periods ``k0`` to ``k1`` of a world process's life, as its shell drives the core:
    the period's decisions and poses, then every live agent's command (its report before
    it every seventh period: reports may overtake commands), liveness changes of f2."""
    for k in range(k0, k1):
        t = k * PERIOD
        if k == LOST.start and dog.liveness("f2", False, t):
            gt.note(t, "robot_lost", robot="f2")
        if k == LOST.stop and dog.liveness("f2", True, t):
            gt.note(t, "robot_alive", robot="f2")
        dog.period(gt, t)
        for rid in ROBOTS:
            gt.pose(rid, t)
        if k == 50:
            gt.note(t, "chaos_start", fault="kill", target="f1", index=3)
        for i, rid in enumerate(ROBOTS):
            if rid == "f2" and k in LOST:
                continue
            epoch = 2 if rid == "f2" and k >= LOST.stop else 1
            v, w = 0.8 * i + 0.3 * math.sin(0.1 * k + i), 0.2 * math.cos(0.07 * k * (i + 1))
            tel = _telemetry(rid, epoch, k, v, w)
            if k % 7 == 0:
                gt.telemetry(tel)
            tc = t + 0.013 * (i + 1)
            assert gt.command(CommandMsg(rid, epoch, k, v, w, PERIOD), tc) is None
            dog.command(rid, tc)
            gt.pose_ahead(rid, t + PERIOD)
            if k % 7:
                gt.telemetry(tel)


def fresh() -> tuple[GroundTruth, Watchdog]:
    gt, dog = GroundTruth(SPEC), Watchdog(ROBOTS, PERIOD)
    for rid in ROBOTS:
        dog.liveness(rid, True, None)
    gt.note(0.0, "run_start")
    return gt, dog


def through_file(gt: GroundTruth, dog: Watchdog, shell: dict | None = None) -> object:
    """The checkpoint as a world process writes and reads it (msgpack)."""
    body = msgpack.packb(checkpoint(gt, dog, shell or {}, SCN_ID), use_bin_type=True)
    return msgpack.unpackb(body, raw=False)


def _all(gt: GroundTruth, dog: Watchdog) -> str:
    """Everything the run leaves (the record, its metrics, the watchdog), exactly."""
    rec = gt.record()
    m = run_metrics(SPEC, "up", 0, gt.duration_s, rec.ticks, rec.samples, rec.counters)
    return repr((rec, m, dog.state(), gt.watchdog_stops))


def test_a_checkpoint_round_trips_exactly() -> None:
    gt, dog = fresh()
    drive(gt, dog, 0, 60)
    shell = {"chaos_events": [{"index": 3, "phase": "start"}], "cpu_s": 1.5}
    r = restore(SPEC, through_file(gt, dog, shell), SCN_ID)
    assert r.shell == shell
    again = msgpack.packb(checkpoint(r.gt, r.watchdog, r.shell, SCN_ID), use_bin_type=True)
    assert again == msgpack.packb(checkpoint(gt, dog, shell, SCN_ID), use_bin_type=True)
    assert _all(r.gt, r.watchdog) == _all(gt, dog)


@pytest.mark.parametrize("at", [1, 32, 40, 60, 200])
def test_a_restored_world_continues_exactly_as_one_that_never_stopped(at: int) -> None:
    """Checkpoint after ``at`` periods (before f2's absence, while the watchdog brakes it,
    once it stands, after it returned and after a chaos note), restore, continue to the end
    of the run: identical to an uninterrupted run."""
    end = int(SPEC.duration_s / PERIOD) + 1
    whole, whole_dog = fresh()
    drive(whole, whole_dog, 0, end)
    gt, dog = fresh()
    drive(gt, dog, 0, at)
    r = restore(SPEC, through_file(gt, dog), SCN_ID)
    drive(r.gt, r.watchdog, at, end)
    assert r.gt.ended and whole.ended
    assert _all(r.gt, r.watchdog) == _all(whole, whole_dog)
    assert any(e["event"] == "watchdog_stop" for e in r.gt.events)  # f2's, while lost


def test_a_world_back_from_an_outage_brakes_every_robot_in_between() -> None:
    gt, dog = fresh()
    drive(gt, dog, 0, 20)
    r = restore(SPEC, through_file(gt, dog), SCN_ID)
    from_s = r.gt.now_s
    back_s = from_s + 2.05
    r.watchdog.resume(r.gt, back_s)
    # The grid has no gap: every period from 0 to the return was sampled.
    n = len(r.gt.samples.t_s)
    assert r.gt.samples.t_s == [k * PERIOD for k in range(n)]
    assert n == math.floor(back_s / PERIOD + 1e-9) + 1
    assert all(r.gt.world.command(rid) == (0.0, 0.0) for rid in ROBOTS)  # stopped by then
    # Braked within the bounds: a robot's distance per period shrinks by at most a·δ².
    k0 = round(from_s / PERIOD)
    for rid in ROBOTS:
        xy = [p[:2] for p in r.gt.samples.poses[rid][k0:]]
        steps = [math.dist(a, b) for a, b in itertools.pairwise(xy)]
        assert steps[0] > 0.01  # it was moving
        for a, b in itertools.pairwise(steps):
            assert a - b <= SPEC.a_v_max_mps2 * PERIOD**2 + 1e-9
    resumed = [e for e in r.gt.events if e["event"] == "world_resumed"]
    assert resumed == [{"t_s": back_s, "event": "world_resumed", "from_s": from_s}]
    stops = {e["robot"] for e in r.gt.events if e["event"] == "watchdog_stop"}
    assert stops == set(ROBOTS)
    # Silences count from the return: the agents' next commands are not late.
    assert r.watchdog.period(r.gt, back_s + PERIOD) == []


def _corrupt(change) -> str:
    gt, dog = fresh()
    drive(gt, dog, 0, 5)
    state = through_file(gt, dog)
    change(state)
    with pytest.raises(CheckpointError) as exc:
        restore(SPEC, state, SCN_ID)
    return str(exc.value)


def test_a_checkpoint_that_cannot_be_resumed_says_why() -> None:
    assert "format: 0" in _corrupt(lambda s: s.update(format=0))
    assert "run.scenario" in _corrupt(lambda s: s["run"].update(scenario="other"))
    assert "run.robots" in _corrupt(lambda s: s["run"].update(robots=["leader"]))
    assert "ground_truth: KeyError" in _corrupt(lambda s: s["ground_truth"].pop("ticks"))
    bad_tick = lambda s: s["ground_truth"]["ticks"]["f1"][0].pop()  # noqa: E731
    assert "ground_truth: ValueError" in _corrupt(bad_tick)
    assert "watchdog: TypeError" in _corrupt(lambda s: s["watchdog"].update(alive=3))
    assert "shell: a map" in _corrupt(lambda s: s.update(shell=[]))
    with pytest.raises(CheckpointError, match="a map expected"):
        restore(SPEC, [1, 2], SCN_ID)
