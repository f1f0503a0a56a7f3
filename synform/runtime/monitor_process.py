"""The monitor process: watches a fleet over Zenoh and logs it to Rerun as it runs.

It subscribes to the world's pose publications (``world/pose/*``), the agents' telemetry
(``telemetry/*``), their state messages before and after the emulator (``tx/*``,
``rx/*/*``: the per-link delay it sees), the emulator's statistics and every liveliness
token, and logs them through :class:`~synform.observe.recording.FormationLogger`, the same entities
``synform sim --record`` writes (``docs/monitoring.md``).

Zenoh callbacks only enqueue ``(kind, key, payload, arrival)``; one thread (:meth:`Monitor.run`)
decodes, validates and logs, so the logger stays single-threaded. Bad payloads are counted
drops (``DropLog``), never a crash.

True time: the world stamps each pose publication with its true time ``t``. The monitor maps
its own monotonic clock onto true time with :class:`TrueClock` and stamps telemetry, link
delays and statistics with the true time of their arrival (a few ms after the tick they
report). Each robot's own clock comes with its telemetry (``t_local``).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import Counter, OrderedDict, deque
from dataclasses import dataclass, field

from synform import wire
from synform.messages import PoseMsg, Telemetry
from synform.observe.recording import FormationLogger, Pose
from synform.runtime.drop_log import DropLog
from synform.runtime.transport import Bus, Callback
from synform.scenario.fault_commands import fault_window_events
from synform.scenario.schema import Scenario
from synform.sim_world.records import tick_record

log = logging.getLogger("synform.monitor")

QUEUE_MAX = 20_000  # messages waiting for the logging thread; beyond: counted drops
TX_REMEMBERED = 4096  # state messages kept to match their deliveries (link delay)
CLOCK_WINDOW = 100  # pose publications the true-time offset is fitted over (10 s at δ=0.1)
EARLY_MAX = 256  # telemetry kept until the first pose publication gives true time
POSE_GROUPS_MAX = 8  # publication instants waiting for their other robots' poses


# -- pure parts ----------------------------------------------------------------------------


class TrueClock:
    """The world's true time as a function of this process's monotonic clock.

    A publication stamped ``t`` arrives at ``arrival = t + offset + latency`` with
    ``latency >= 0``, so the smallest ``arrival - t`` over recent publications is the offset
    up to the smallest latency seen (≈ 0.2 ms on loopback). A window (not all time) lets the
    fit follow the slow drift between two hosts' clocks; true time going back (a new run)
    starts the fit afresh.
    """

    def __init__(self, window: int = CLOCK_WINDOW) -> None:
        self._diffs: deque[float] = deque(maxlen=window)
        self._last_t_s = -math.inf
        self.offset_s: float | None = None

    def observe(self, t_true_s: float, arrival_s: float) -> None:
        if t_true_s < self._last_t_s - 1.0:
            self._diffs.clear()
        self._last_t_s = t_true_s
        self._diffs.append(arrival_s - t_true_s)
        self.offset_s = min(self._diffs)

    def true_time(self, arrival_s: float) -> float | None:
        """True time at ``arrival_s`` (None before the first publication)."""
        return None if self.offset_s is None else arrival_s - self.offset_s


@dataclass
class PoseGroups:
    """Collects the world's per-robot pose publications into one sample per instant.

    The world publishes every robot's pose with the same ``t``; an instant is complete when
    every robot's pose arrived, or when a later instant starts (poses are droppable).
    """

    robots: frozenset[str]
    max_pending: int = POSE_GROUPS_MAX
    _pending: OrderedDict[float, dict[str, Pose]] = field(default_factory=OrderedDict)

    def add(self, pose: PoseMsg) -> list[tuple[float, dict[str, Pose]]]:
        """The instants ``pose`` completes, oldest first."""
        out = []
        group = self._pending.setdefault(pose.t_s, {})
        group[pose.robot] = (pose.x_m, pose.y_m, pose.theta_rad)
        for t in list(self._pending):
            if t < pose.t_s or len(self._pending) > self.max_pending:
                out.append((t, self._pending.pop(t)))
        if group.keys() >= self.robots:
            out.append((pose.t_s, self._pending.pop(pose.t_s)))
        return out

    def flush(self) -> list[tuple[float, dict[str, Pose]]]:
        out = list(self._pending.items())
        self._pending.clear()
        return out


class DelayMatcher:
    """Each delivery (``rx``) matched to its message's ``tx`` by payload (the emulator
    relays bytes unchanged): the link delay as this process saw both arrive. A delivery
    that overtook its tx on the way here (almost no delay) waits for it. Both sides keep at
    most ``size`` payloads, forgetting the oldest.
    """

    def __init__(self, size: int = TX_REMEMBERED) -> None:
        self._size = size
        self._tx: OrderedDict[bytes, float] = OrderedDict()  # payload -> arrival
        self._early_rx: OrderedDict[bytes, list[tuple[str, float]]] = OrderedDict()

    def tx(self, payload: bytes, arrival_s: float) -> list[tuple[str, float, float]]:
        """``(rx key, its arrival, delay)`` of the deliveries of ``payload`` that came first."""
        self._tx[payload] = arrival_s
        _bound(self._tx, self._size)
        return [(key, at_s, at_s - arrival_s) for key, at_s in self._early_rx.pop(payload, [])]

    def rx(self, key: str, payload: bytes, arrival_s: float) -> tuple[float | None, bool]:
        """The delay of this delivery (None until its tx arrives), and whether a delivery
        still waiting for its tx was forgotten to make room (sent before this process
        listened, or never sent)."""
        sent_s = self._tx.get(payload)
        if sent_s is not None:
            return arrival_s - sent_s, False
        self._early_rx.setdefault(payload, []).append((key, arrival_s))
        return None, _bound(self._early_rx, self._size)


class HeldCommands:
    """Whether a report of an instant without a pose stands for a tick: such an instant
    sends its held command again (or the safe stop's), except before its agent's first
    pose, when it has no command to hold (docs/protocol.md, "Run lifecycle")."""

    def __init__(self) -> None:
        self._posed: dict[str, int] = {}  # robot -> the epoch that has had a pose

    def is_tick(self, tel: Telemetry) -> bool:
        if tel.action != "no_pose":
            self._posed[tel.robot] = tel.epoch
            return True
        return self._posed.get(tel.robot) == tel.epoch


def _bound(d: OrderedDict, size: int) -> bool:
    """Forget the oldest entry beyond ``size``; whether one was forgotten."""
    if len(d) <= size:
        return False
    d.popitem(last=False)
    return True


# -- the process shell ---------------------------------------------------------------------


class Monitor:
    """Subscriptions (enqueue only) and the one thread that logs (:meth:`run`)."""

    def __init__(self, bus: Bus, scn: Scenario, logger: FormationLogger) -> None:
        self.scn = scn
        self.logger = logger
        self.drops = DropLog(log)
        self.seen: Counter[str] = Counter()  # accepted messages per kind
        self.clock = TrueClock()
        self._queue: queue.Queue[tuple[str, str, bytes, float]] = queue.Queue(QUEUE_MAX)
        self._groups = PoseGroups(frozenset(scn.robots))
        self._pose: dict[str, Pose] = {}
        self._delays = DelayMatcher()
        self._held = HeldCommands()
        self._before_clock: deque[tuple[str, bytes, float]] = deque()
        self._faults = deque(
            sorted(fault_window_events(scn.network, scn.duration_s), key=lambda e: e["t_s"])
        )
        prefix, fleet = wire.key_prefix(scn.fleet), scn.fleet
        for kind, key in (
            ("pose", wire.key_pose(fleet, "*")),
            ("telemetry", wire.key_telemetry(fleet, "*")),
            ("stats", wire.key_emulator_stats(fleet)),
            ("tx", wire.key_tx(fleet, "*")),
            ("rx", wire.key_rx(fleet, "*", "*")),
        ):
            bus.subscribe(key, self._enqueuer(kind))
        bus.watch_alive(wire.key_alive(fleet, "**"), self._enqueue_alive)
        self._prefix_len = len(prefix) + 1

    # -- Zenoh threads: enqueue and return ----------------------------------------------------

    def _put(self, item: tuple[str, str, bytes, float]) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.drops.drop("queue_full", item[1])

    def _enqueuer(self, kind: str) -> Callback:
        def callback(key: str, payload: bytes) -> None:
            self._put((kind, key, payload, time.monotonic()))

        return callback

    def _enqueue_alive(self, key: str, alive: bool) -> None:
        self._put(("alive" if alive else "lost", key, b"", time.monotonic()))

    # -- the logging thread ------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Log what arrives until ``stop`` is set."""
        while not stop.is_set():
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            self._handle(*item)

    def finish(self) -> None:
        """Log what is still queued (call after the subscriptions are gone)."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            self._handle(*item)
        for t, poses in self._groups.flush():
            self.logger.world(t, poses)

    def _handle(self, kind: str, key: str, payload: bytes, arrival_s: float) -> None:
        try:
            getattr(self, f"_on_{kind}")(key, payload, arrival_s)
        except wire.WireError as exc:
            self.drops.drop(f"{kind}_malformed", f"{key}: {exc}")

    def _on_pose(self, key: str, payload: bytes, arrival_s: float) -> None:
        pose = wire.decode_pose(payload)
        if pose.robot != wire.key_last(key) or pose.robot not in self.scn.robots:
            self.drops.drop("pose_wrong_robot", f"{pose.robot!r} on {key}")
            return
        self.seen["pose"] += 1
        self.clock.observe(pose.t_s, arrival_s)
        while self._before_clock:
            self._handle("telemetry", *self._before_clock.popleft())
        for t, poses in self._groups.add(pose):
            while self._faults and self._faults[0]["t_s"] <= t:
                self.logger.event(self._faults.popleft())
            self.logger.world(t, poses)
            self._pose.update(poses)

    def _on_telemetry(self, key: str, payload: bytes, arrival_s: float) -> None:
        tel = wire.decode_telemetry(payload)
        if tel.robot != wire.key_last(key) or tel.robot not in self.scn.robots:
            self.drops.drop("telemetry_wrong_robot", f"{tel.robot!r} on {key}")
            return
        t = self.clock.true_time(arrival_s)
        if t is None:  # overtook the world's first poses on the way here: after them
            self._before_clock.append((key, payload, arrival_s))
            if len(self._before_clock) > EARLY_MAX:
                self.drops.drop("telemetry_before_start", self._before_clock.popleft()[0])
            return
        self.seen["telemetry"] += 1
        if tel.action == "no_pose":  # no controller step; a tick if it sent a command
            self.logger.event({"t_s": t, "robot": tel.robot, "event": "no_pose", "step": tel.step})
        if not self._held.is_tick(tel):
            return
        # phase error needs the leader's ticks in true time: the world's run folder has it
        self.logger.tick(
            tick_record(tel.robot, tel.step, t, self._pose.get(tel.robot), tel.command, tel)
        )
        if tel.syn_point:
            ev = {"t_s": t, "robot": tel.robot, "event": "syn_point", "seq": tel.seq_used}
            self.logger.event(ev)

    def _on_stats(self, key: str, payload: bytes, arrival_s: float) -> None:
        stats = wire.decode_emulator_stats(payload)
        t = self.clock.true_time(arrival_s)
        if t is not None:  # before T = 0 there is nothing to count yet
            self.seen["stats"] += 1
            self.logger.link_stats(t, stats)

    def _on_tx(self, key: str, payload: bytes, arrival_s: float) -> None:
        for rx_key, rx_arrival_s, delay_s in self._delays.tx(payload, arrival_s):
            self._link_delay(rx_key, rx_arrival_s, delay_s)

    def _on_rx(self, key: str, payload: bytes, arrival_s: float) -> None:
        delay_s, forgot = self._delays.rx(key, payload, arrival_s)
        if forgot:
            self.drops.drop("rx_unmatched", key)
        if delay_s is not None:
            self._link_delay(key, arrival_s, delay_s)

    def _link_delay(self, key: str, arrival_s: float, delay_s: float) -> None:
        receiver, _, sender = key[self._prefix_len + 3 :].partition("/")
        t = self.clock.true_time(arrival_s)
        if t is None or (sender, receiver) not in self.logger.scn.links:
            self.drops.drop("rx_unknown_link", key)
            return
        self.seen["rx"] += 1
        self.logger.link_delay(t, sender, receiver, delay_s)

    def _on_alive(self, key: str, payload: bytes, arrival_s: float) -> None:
        self._alive_event(key, True, arrival_s)

    def _on_lost(self, key: str, payload: bytes, arrival_s: float) -> None:
        self._alive_event(key, False, arrival_s)

    def _alive_event(self, key: str, alive: bool, arrival_s: float) -> None:
        name = key[self._prefix_len + len("alive/") :]
        t = self.clock.true_time(arrival_s)
        ev: dict = {"t_s": 0.0 if t is None else max(0.0, t), "event": "alive" if alive else "lost"}
        if name.startswith("agent/"):
            ev["robot"] = name[len("agent/") :]
        else:
            ev["process"] = name
        self.logger.event(ev)

    def summary(self) -> str:
        drops = dict(self.drops.counts)
        if self.logger.dropped:
            drops["not_logged"] = self.logger.dropped
        seen = ", ".join(f"{k} {n}" for k, n in sorted(self.seen.items())) or "nothing"
        bad = ", ".join(f"{k} {n}" for k, n in sorted(drops.items())) or "none"
        return f"received {seen}; dropped {bad}"
