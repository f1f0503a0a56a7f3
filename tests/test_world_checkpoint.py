"""A world checkpoint (``sim_world.checkpoint``) round-trips exactly, a world restored from
one continues exactly as one that never stopped, a world back from an outage brakes every
robot in between, and a checkpoint that cannot be resumed is refused naming why."""

from __future__ import annotations

import functools
import itertools
import math

import msgpack
import pytest

from synform import assembly
from synform.messages import CommandMsg, Telemetry
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.checkpoint import Checkpointer, CheckpointError, Restored, restore
from synform.sim_world.ground_truth import SEAL_S, GroundTruth
from synform.sim_world.metrics import run_metrics
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.watchdog import Watchdog

SPEC: RunSpec = assembly.run_spec(load_scenario(resolve_scenario("chaos_trio"), ["duration_s=30"]))
ROBOTS = tuple(SPEC.order())
PERIOD = SPEC.period_s
SCN_ID = "chaos_trio@test"
LOST = range(38, 53)  # periods in which f2's agent is gone; it returns with a new epoch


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
    it every seventh period: reports may overtake commands), liveness changes of f2, a
    chaos note, a report without a command."""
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
        if k == 20:  # a report whose command never comes (it stays waiting for it)
            gt.telemetry(_telemetry("f1", 1, 10_000, 0.0, 0.0))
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


def _msgpack(obj: dict) -> object:
    return msgpack.unpackb(msgpack.packb(obj, use_bin_type=True), raw=False)


class Journal:
    """Checkpoints as a world process keeps them: each chunk appended, the head replaced,
    both through msgpack."""

    def __init__(self) -> None:
        self.cp = Checkpointer(SCN_ID)
        self.chunks: list = []
        self.head: object = None
        self.sizes: list[tuple[int, int]] = []  # (chunk, head) bytes per checkpoint

    def take(self, gt: GroundTruth, dog: Watchdog, shell: dict | None = None) -> None:
        build_chunk, head = self.cp.take(gt, dog, shell or {})
        chunk = build_chunk()
        self.sizes.append((len(msgpack.packb(chunk)), len(msgpack.packb(head))))
        self.chunks.append(_msgpack(chunk))
        self.head = _msgpack(head)

    def restore(self) -> Restored:
        return restore(SPEC, self.head, self.chunks, SCN_ID)


def drive_checkpointed(gt: GroundTruth, dog: Watchdog, k0: int, k1: int, j: Journal) -> None:
    """:func:`drive`, with a checkpoint after every tenth period (as the shell does, once
    a second)."""
    for k in range(k0, k1):
        drive(gt, dog, k, k + 1)
        if k % 10 == 9:
            j.take(gt, dog)


def _all(gt: GroundTruth, dog: Watchdog) -> str:
    """Everything the run leaves (the record, its metrics, the watchdog), exactly."""
    rec = gt.record()
    m = run_metrics(SPEC, "up", 0, gt.duration_s, rec.ticks, rec.samples, rec.counters)
    chunk, head, mark = gt.state({"samples": 0, "events": 0, "ticks": {}})
    return repr((rec, m, dog.state(), chunk(), head, mark))


def test_a_checkpoint_round_trips_exactly() -> None:
    gt, dog = fresh()
    j = Journal()
    drive_checkpointed(gt, dog, 0, 59, j)
    shell = {"chaos_events": [{"index": 3, "phase": "start"}], "cpu_s": 1.5}
    j.take(gt, dog, shell)
    r = j.restore()
    assert r.shell == shell
    assert _all(r.gt, r.watchdog) == _all(gt, dog)
    assert (r.checkpointer.chunks, r.checkpointer.mark) == (j.cp.chunks, j.cp.mark)


END = int(SPEC.duration_s / PERIOD) + 1


@functools.cache
def _uninterrupted() -> str:
    gt, dog = fresh()
    drive(gt, dog, 0, END)
    assert gt.ended
    return _all(gt, dog)


@pytest.mark.parametrize("killed_at", [5, 41, 50, 61, 200, END])
def test_a_restored_world_continues_exactly_as_one_that_never_stopped(killed_at: int) -> None:
    """A world killed after ``killed_at`` periods (before its first checkpoint, while the
    watchdog brakes f2, once it stands, after it returned, after a chaos note, at the end),
    restored from its last checkpoint and driven on from there to the end of the run leaves
    exactly what an uninterrupted, never checkpointed run leaves."""
    gt, dog = fresh()
    j = Journal()
    drive_checkpointed(gt, dog, 0, killed_at, j)
    if not j.chunks:  # killed before any checkpoint: a new run
        gt, dog, last = *fresh(), -1
    else:
        r = j.restore()
        gt, dog, last = r.gt, r.watchdog, 10 * len(j.chunks) - 1
    drive(gt, dog, last + 1, END)
    assert gt.ended
    assert _all(gt, dog) == _uninterrupted()
    assert any(e["event"] == "watchdog_stop" for e in gt.events)  # f2's, while lost


def test_a_checkpoint_costs_what_changed_not_the_run_so_far() -> None:
    gt, dog = fresh()
    j = Journal()
    drive_checkpointed(gt, dog, 0, END, j)
    chunks, heads = zip(*j.sizes[1:-1], strict=True)  # a second of the run each
    assert max(chunks) < 2 * min(chunks) and max(heads) < 2 * min(heads)
    assert max(heads) < 4_000  # the ticks not sealed yet: this period's


def test_a_report_too_late_or_twice_is_dropped() -> None:
    gt, dog = fresh()
    drive(gt, dog, 0, 1)
    gt.command(CommandMsg("f1", 1, 1, 0.5, 0.0), 0.1)
    gt.advance(0.1 + SEAL_S + PERIOD)
    assert gt.telemetry(_telemetry("f1", 1, 1, 0.5, 0.0)) == "late"
    assert gt.telemetry(_telemetry("f1", 1, 0, 0.5, 0.0)) == "duplicate"


def test_a_world_back_from_an_outage_brakes_every_robot_in_between() -> None:
    gt, dog = fresh()
    j = Journal()
    drive_checkpointed(gt, dog, 0, 20, j)
    r = j.restore()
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
    j = Journal()
    drive_checkpointed(gt, dog, 0, 20, j)
    change(j.head, j.chunks)
    with pytest.raises(CheckpointError) as exc:
        j.restore()
    return str(exc.value)


def test_a_checkpoint_that_cannot_be_resumed_says_why() -> None:
    assert "format: 0" in _corrupt(lambda h, c: h.update(format=0))
    assert "run.scenario" in _corrupt(lambda h, c: h["run"].update(scenario="other"))
    assert "run.robots" in _corrupt(lambda h, c: h["run"].update(robots=["leader"]))
    assert "journal.chunks" in _corrupt(lambda h, c: c.pop())
    assert "journal.mark" in _corrupt(lambda h, c: c[0]["events"].pop())
    assert "ground_truth: KeyError" in _corrupt(lambda h, c: h["ground_truth"].pop("ticks"))
    bad_tick = lambda h, c: c[1]["ticks"]["f1"][0].pop()  # noqa: E731
    assert "ground_truth: ValueError" in _corrupt(bad_tick)
    short = lambda h, c: c[0]["samples"]["t_s"].pop()  # noqa: E731
    assert "samples: columns of different lengths" in _corrupt(short)
    assert "watchdog: TypeError" in _corrupt(lambda h, c: h["watchdog"].update(alive=3))
    assert "shell: a map" in _corrupt(lambda h, c: h.update(shell=[]))
    with pytest.raises(CheckpointError, match="a map expected"):
        restore(SPEC, [1, 2], [], SCN_ID)
