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
import operator
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from synform.messages import CommandMsg, Telemetry
from synform.sim_world.formation import formation_error_m
from synform.sim_world.records import TickRecord, WorldSamples, tick_record
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.world import World, braked

_EXTRAPOLATION_TICKS = 20  # the leader's recent period is fitted over this many ticks
_TELEMETRY_FIELDS = tuple(f.name for f in fields(Telemetry))
_telemetry_fields = operator.attrgetter(*_TELEMETRY_FIELDS)
# A report more than this late for its tick is dropped (``telemetry_late``): older ticks
# are final, so a checkpoint journals each of them once.
SEAL_S = 1.0

# How far a checkpoint's journal got: samples, events, and per robot sealed ticks, in order.
Mark = dict[str, Any]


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
    measured: tuple[float, float, float] | None = None  # the pose delivered for it (noise)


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
        self.world = spec.new_world()
        self.samples = new_samples(spec)
        self._grid_n = grid_size(self.duration_s, spec.period_s)
        self._ticks: dict[str, dict[tuple[int, int], _Tick]] = {rid: {} for rid in spec.robots}
        self._tick_keys: dict[str, list[tuple[int, int]]] = {rid: [] for rid in spec.robots}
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

    def measured(self, rid: str, t_s: float) -> tuple[float, float, float]:
        """The pose robot ``rid`` receives for ``t_s`` (now or ahead, as :meth:`pose_ahead`):
        the world's model predicts it under the held command, then measures it."""
        return self.world.measure(rid, max(t_s, self.now_s))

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
            # The pose delivered for this instant (an older one: the instant had none).
            measured = self.world.last_measured(rid, t_s - self.spec.period_s / 2)
            tick = _Tick(t_s, pose, (cmd.v_mps, cmd.w_radps), None, measured)
            tick.telemetry = self._early.pop((rid, cmd.epoch, cmd.step), None)
            self._ticks[rid][(cmd.epoch, cmd.step)] = tick
            self._tick_keys[rid].append((cmd.epoch, cmd.step))  # a key comes once (not stale)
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
        tick = self._ticks[rid].get((tel.epoch, tel.step))
        if tick is None and tel.action == "no_pose":
            return None  # an instant without a pose may send no command: nothing to attach
        if tick is not None and self.sealed(tick):  # a tick's record changes only this long
            return "duplicate" if tick.telemetry is not None else "late"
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

    # -- checkpoints (sim_world.checkpoint) -----------------------------------------------

    def sealed(self, tick: _Tick) -> bool:
        """A tick that can no longer change: it has its report, or is ``SEAL_S`` old."""
        return tick.telemetry is not None or tick.t_true_s < self.now_s - SEAL_S

    def state(self, mark: Mark) -> tuple[Callable[[], dict[str, Any]], dict[str, Any], Mark]:
        """The state as plain values, in two parts: what the record gained since ``mark``
        and will never change again (samples, events, sealed ticks: a journal's next
        chunk), and all the rest (small: poses, held commands, the ticks not sealed yet);
        and the mark after the chunk. Costs what was added, not the run's length; shares
        nothing that changes later (rows are new lists, reports and events immutable).

        The chunk comes as a function that builds it: its ticks are sealed, so they can be
        turned into rows after the caller lets the world go on (the shell takes the state
        under the lock every command waits for; at 100 robots the rows were most of it)."""
        smp = self.samples
        n, m = mark["samples"], mark["events"]
        sealed, head_ticks = {}, {}
        for rid, by_key in self._ticks.items():
            items = [
                (key, by_key[key]) for key in self._tick_keys[rid][mark["ticks"].get(rid, 0) :]
            ]
            k = 0
            while k < len(items) and self.sealed(items[k][1]):
                k += 1
            sealed[rid] = items[:k]
            head_ticks[rid] = [_tick_row(key, t) for key, t in items[k:]]
        samples = {
            "t_s": smp.t_s[n:],
            "poses": {rid: poses[n:] for rid, poses in smp.poses.items()},
            "formation_error_m": {f: e[n:] for f, e in smp.formation_error_m.items()},
        }
        events = self.events[m:]

        def chunk() -> dict[str, Any]:
            ticks = {rid: [_tick_row(key, t) for key, t in items] for rid, items in sealed.items()}
            return {"samples": samples, "events": events, "ticks": ticks}

        head = {
            "now_s": self.now_s,
            "world": self.world.state(),
            "ticks": head_ticks,
            "last": {rid: list(last) for rid, last in self._last.items()},
            "epochs": {rid: [list(e) for e in eps] for rid, eps in self._epochs.items()},
            "early": [_telemetry_row(t) for t in self._early.values()],
            "watchdog_stops": sorted(self.watchdog_stops),
        }
        after = {
            "samples": len(smp.t_s),
            "events": len(self.events),
            "ticks": {rid: mark["ticks"].get(rid, 0) + len(s) for rid, s in sealed.items()},
        }
        return chunk, head, after

    @classmethod
    def from_state(
        cls, spec: RunSpec, chunks: Iterable[dict[str, Any]], head: dict[str, Any]
    ) -> GroundTruth:
        """The ground truth :meth:`state` described: its chunks in order, then the head
        (malformed: KeyError, TypeError or ValueError, which ``sim_world.checkpoint`` names)."""
        gt = cls(spec)
        smp = gt.samples
        for c in chunks:
            s = c["samples"]
            smp.t_s.extend(float(t) for t in s["t_s"])
            for rid, poses in s["poses"].items():
                smp.poses[rid].extend(_triple(p) for p in poses)
            for f, errs in s["formation_error_m"].items():
                smp.formation_error_m[f].extend(float(e) for e in errs)
            gt.events.extend(dict(e) for e in c["events"])
            gt._add_ticks(c["ticks"])
        columns = [smp.t_s, *smp.poses.values(), *smp.formation_error_m.values()]
        if len({len(c) for c in columns}) != 1:
            raise ValueError("samples: columns of different lengths")
        gt._add_ticks(head["ticks"])
        gt.now_s = float(head["now_s"])
        gt.world = World.from_state(head["world"], spec.worlds())
        gt._last = {rid: (int(ep), int(step)) for rid, (ep, step) in head["last"].items()}
        gt._epochs = {
            rid: [(int(ep), float(t)) for ep, t in eps] for rid, eps in head["epochs"].items()
        }
        early = [_telemetry(row) for row in head["early"]]
        gt._early = {(t.robot, t.epoch, t.step): t for t in early if t is not None}
        gt.watchdog_stops = set(head["watchdog_stops"])
        return gt

    def _add_ticks(self, ticks: dict[str, list]) -> None:
        for rid, rows in ticks.items():
            by_key, keys = self._ticks[rid], self._tick_keys[rid]
            for ep, step, t, x, y, th, v, w, tel, meas in rows:
                key = (int(ep), int(step))
                by_key[key] = _Tick(
                    float(t),
                    _triple((x, y, th)),
                    (float(v), float(w)),
                    _telemetry(tel),
                    None if meas is None else _triple(meas),
                )
                keys.append(key)

    def _row(self, tables: dict, rid: str, leader: str | None, step: int, t: _Tick) -> TickRecord:
        tel = t.telemetry
        phase = None
        if tel is not None and leader is not None and tel.seq_used is not None:
            lt = self._leader_time(
                tables, leader, t.t_true_s, tel.seq_used + (tel.ahead_steps or 0.0)
            )
            phase = None if lt is None else t.t_true_s - lt
        return tick_record(rid, step, t.t_true_s, t.pose, t.command, tel, phase, t.measured)


def _tick_row(key: tuple[int, int], t: _Tick) -> list:
    meas = None if t.measured is None else list(t.measured)
    return [*key, t.t_true_s, *t.pose, *t.command, _telemetry_row(t.telemetry), meas]


def _triple(p: Iterable[float]) -> tuple[float, float, float]:
    x, y, th = p
    return float(x), float(y), float(th)


def _telemetry_row(tel: Telemetry | None) -> tuple | None:
    return None if tel is None else _telemetry_fields(tel)


def _telemetry(row: list | tuple | None) -> Telemetry | None:
    """A report from :func:`_telemetry_row`'s list, with the tuples the wire decoder makes."""
    if row is None:
        return None
    d = dict(zip(_TELEMETRY_FIELDS, row, strict=True))
    d["error"] = None if d["error"] is None else _triple(d["error"])
    v, w = d["command"]
    d["command"] = (float(v), float(w))
    d["counters"] = {str(k): int(n) for k, n in d["counters"].items()}
    return Telemetry(**d)
