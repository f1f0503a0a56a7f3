"""Ground truth of a run: the regular-grid world samples, and the tick table of a real run.

``record_sample`` is the one definition of a ground-truth sample (both shells use it).
:class:`GroundTruth` is what the world process keeps during a real-time run (pure: every
time is an argument). It is fed every accepted command with the true time it arrived at
(≈ that tick's true time; the command takes effect from then), every telemetry report and
the passing of true time, and produces the same ``TickRecord`` rows, ``WorldSamples`` and
counters as the sim shell, so one metrics definition serves both.

Phase error (docs/metrics.md) needs the true time at which the leader sampled a given
(fractional) step: the world knows it from the leader's own commands, interpolated between
its ticks and extrapolated at the edges with the leader's recent real period.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from synform.messages import CommandMsg, Telemetry
from synform.sim_world.formation import formation_error_m
from synform.sim_world.records import TickRecord, WorldSamples, tick_record
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.world import World, braked

_EXTRAPOLATION_TICKS = 20  # the leader's recent period is fitted over this many ticks


def new_samples(spec: RunSpec) -> WorldSamples:
    return WorldSamples(
        poses={rid: [] for rid in spec.order()}, formation_error_m={f: [] for _, f in spec.links}
    )


def grid_size(duration_s: float, period_s: float) -> int:
    """Samples at 0, δ, 2δ, ... up to and including ``duration_s``."""
    return math.floor(duration_s / period_s + 1e-9) + 1


def record_sample(spec: RunSpec, world: World, samples: WorldSamples, t_s: float) -> None:
    """Every robot's true pose at ``t_s`` and every follower's formation error (eq. 5)."""
    samples.t_s.append(t_s)
    for rid in samples.poses:
        samples.poses[rid].append(world.pose_at(rid, t_s))
    for s, f in spec.links:
        fr = spec.robots[f]
        samples.formation_error_m[f].append(
            formation_error_m(samples.poses[f][-1][:2], samples.poses[s][-1], fr.rho_m, fr.phi_rad)
        )


def tick_time_at(steps: np.ndarray, times_s: np.ndarray, step: float) -> float:
    """True time of (fractional) ``step`` from known (step, time) pairs, steps ascending."""
    assert steps.size == times_s.size and steps.size > 0
    if steps.size == 1:
        return float(times_s[0])  # one point: no rate to extrapolate with
    if steps[0] <= step <= steps[-1]:
        return float(np.interp(step, steps, times_s))
    k = min(_EXTRAPOLATION_TICKS, steps.size - 1)
    if step > steps[-1]:
        s0, s1, t0, t1 = steps[-1 - k], steps[-1], times_s[-1 - k], times_s[-1]
        return float(t1 + (step - s1) * (t1 - t0) / (s1 - s0))
    s0, s1, t0, t1 = steps[0], steps[k], times_s[0], times_s[k]
    return float(t0 + (step - s0) * (t1 - t0) / (s1 - s0))


@dataclass
class _Tick:
    t_true_s: float
    pose: tuple[float, float, float]
    command: tuple[float, float]
    telemetry: Telemetry | None = None


@dataclass
class RunRecord:
    """What a real run leaves for the metrics and the run folder."""

    ticks: dict[str, list[TickRecord]]
    samples: WorldSamples
    counters: dict[str, dict[str, int]]  # per robot: as reported at its last tick
    deadline_misses: dict[str, int]
    telemetry: dict[str, list[Telemetry]]  # per robot, in tick order
    events: list[dict] = field(default_factory=list)


class GroundTruth:
    """The world, its sample grid and every tick's ground truth (thread-unsafe: lock it)."""

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        self.duration_s = spec.duration_s
        self.world = World({rid: r.pose for rid, r in spec.robots.items()})
        self.samples = new_samples(spec)
        self._grid_n = grid_size(self.duration_s, spec.period_s)
        self._ticks: dict[str, dict[tuple[int, int], _Tick]] = {rid: {} for rid in spec.robots}
        self._last: dict[str, tuple[int, int]] = {}  # (epoch, step) of the last command
        self._epochs: dict[str, list[tuple[int, float]]] = {rid: [] for rid in spec.robots}
        self._early: dict[tuple[str, int, int], Telemetry] = {}  # telemetry before its cmd
        self.watchdog_stops: set[str] = set()  # robots the watchdog is braking now
        self.events: list[dict] = []
        self.now_s = 0.0

    @property
    def ended(self) -> bool:
        return len(self.samples.t_s) >= self._grid_n

    def advance(self, t_s: float) -> None:
        """True time has reached ``t_s``: take every grid sample up to it."""
        assert t_s >= self.now_s - 1e-9, "true time never goes back"
        self.now_s = max(self.now_s, t_s)
        period = self.spec.period_s
        while not self.ended and len(self.samples.t_s) * period <= t_s + 1e-9:
            record_sample(self.spec, self.world, self.samples, len(self.samples.t_s) * period)

    def pose(self, rid: str, t_s: float) -> tuple[float, float, float]:
        self.advance(t_s)
        return self.world.pose_at(rid, t_s)

    def pose_ahead(self, rid: str, t_s: float) -> tuple[float, float, float]:
        """The pose at a future ``t_s`` under the command held now: the pose :meth:`pose`
        will return then, unless a command or the watchdog changes it before."""
        return self.world.pose_at(rid, max(t_s, self.now_s))

    def command(self, cmd: CommandMsg, t_s: float) -> str | None:
        """Apply ``cmd`` from ``t_s`` on; None, or why it was dropped."""
        rid = cmd.robot
        if rid not in self._ticks:
            return "unknown_robot"
        last = self._last.get(rid)
        if last is not None and last[0] == cmd.epoch and cmd.step <= last[1]:
            return "stale"  # reordered or repeated: a command never goes back in time
        self.advance(t_s)
        pose = self.world.pose_at(rid, t_s)
        self.world.apply(rid, t_s, self.spec.robots[rid].actuate((cmd.v_mps, cmd.w_radps)))
        if last is None or last[0] != cmd.epoch:
            self._epochs[rid].append((cmd.epoch, t_s))
        self._last[rid] = (cmd.epoch, cmd.step)
        self.watchdog_stops.discard(rid)
        if t_s <= self.duration_s + 1e-9:
            tick = _Tick(t_s, pose, (cmd.v_mps, cmd.w_radps))
            tick.telemetry = self._early.pop((rid, cmd.epoch, cmd.step), None)
            self._ticks[rid][(cmd.epoch, cmd.step)] = tick
        return None

    def brake(self, t_s: float, robots: Iterable[str]) -> list[str]:
        """The robots' own actuator watchdog: ``robots`` (whose agents are gone) brake within
        their acceleration bounds, one period's worth per call (call once per period).
        Returns those it newly started to stop."""
        spec = self.spec
        dv, dw = spec.a_v_max_mps2 * spec.period_s, spec.a_w_max_radps2 * spec.period_s
        newly = []
        for rid in robots:
            v, w = self.world.command(rid)
            if v == 0.0 and w == 0.0:
                continue
            if rid not in self.watchdog_stops:
                self.watchdog_stops.add(rid)
                newly.append(rid)
            self.advance(t_s)
            self.world.apply(rid, t_s, braked((v, w), dv, dw))
        return newly

    def telemetry(self, tel: Telemetry) -> str | None:
        """Attach one tick's report to its command; None, or why it was dropped."""
        rid = tel.robot
        if rid not in self._ticks:
            return "unknown_robot"
        if tel.action == "no_pose":
            return None  # no core tick, no command: nothing to attach
        tick = self._ticks[rid].get((tel.epoch, tel.step))
        if tick is not None:
            tick.telemetry = tel
        elif len(self._early) < 1024:  # it overtook its command; bounded
            self._early[(rid, tel.epoch, tel.step)] = tel
        return None

    def note(self, t_s: float, event: str, **fields: object) -> None:
        self.events.append({"t_s": t_s, "event": event, **fields})

    # -- the run's record -----------------------------------------------------------------

    def _tick_tables(self) -> dict[str, dict[int, tuple[np.ndarray, np.ndarray]]]:
        """Per robot and epoch: its steps (ascending) and their true times."""
        out: dict[str, dict[int, tuple[np.ndarray, np.ndarray]]] = {}
        for rid, ticks in self._ticks.items():
            by_epoch: dict[int, list[tuple[int, float]]] = {}
            for (ep, step), t in ticks.items():
                by_epoch.setdefault(ep, []).append((step, t.t_true_s))
            out[rid] = {}
            for ep, rows in by_epoch.items():
                steps, times = np.array(sorted(rows), dtype=float).T
                out[rid][ep] = (steps, times)
        return out

    def _leader_time(
        self, tables: dict, leader: str, at_true_s: float, step: float
    ) -> float | None:
        """True time at which ``leader`` sampled ``step`` in the epoch it ran at ``at_true_s``."""
        epochs = [ep for ep, t0 in self._epochs[leader] if t0 <= at_true_s]
        if not epochs or epochs[-1] not in tables[leader]:
            return None
        return tick_time_at(*tables[leader][epochs[-1]], step)

    def record(self) -> RunRecord:
        tables = self._tick_tables()
        ticks: dict[str, list[TickRecord]] = {}
        reports: dict[str, list[Telemetry]] = {}
        for rid in self.spec.order():
            leader = self.spec.robots[rid].leader
            rows = sorted(self._ticks[rid].items(), key=lambda kv: kv[1].t_true_s)
            ticks[rid] = [self._row(tables, rid, leader, step, t) for (_, step), t in rows]
            reports[rid] = [t.telemetry for _, t in rows if t.telemetry is not None]
        # Cumulative counters as of each robot's last tick within the run.
        counters = {rid: dict(r[-1].counters) for rid, r in reports.items() if r}
        misses = {rid: r[-1].deadline_misses for rid, r in reports.items() if r}
        syn = [
            {"t_s": r.t_true_s, "robot": r.robot, "event": "syn_point", "seq": r.seq_used}
            for rows in ticks.values()
            for r in rows
            if r.syn_point
        ]
        events = sorted([*self.events, *syn, *self.spec.fault_windows], key=lambda e: e["t_s"])
        return RunRecord(ticks, self.samples, counters, misses, reports, events)

    def _row(self, tables: dict, rid: str, leader: str | None, step: int, t: _Tick) -> TickRecord:
        tel = t.telemetry
        phase = None
        if tel is not None and leader is not None and tel.seq_used is not None:
            lt = self._leader_time(
                tables, leader, t.t_true_s, tel.seq_used + (tel.ahead_steps or 0.0)
            )
            phase = None if lt is None else t.t_true_s - lt
        return tick_record(rid, step, t.t_true_s, t.pose, t.command, tel, phase)
