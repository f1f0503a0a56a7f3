"""The network emulator process: the fleet's Zenoh router, delaying every formation link.

It listens on the fleet's endpoint (every other process connects to it), subscribes
``tx/<sender>`` of every sender with a link (a leaf follower's ``tx`` then reaches nobody,
and its agent does not send it) and, for each link ``sender -> receiver`` of the formation
tree, hands every payload to that link's pure model (``network_emulator.link_models.Link``,
shared with the sim shell) and publishes what the model returns on ``rx/<receiver>/<sender>``
at the returned delivery times (``network_emulator.scheduler``). Payloads are relayed byte for
byte and never decoded, so no payload can crash it. It also serves the scenario on
``scenario``, publishes per-link stats and delivery precision on ``emulator/stats`` every
second (and answers a query there with the current ones), and serves run-time fault
commands on ``emulator/faults`` (``synform.assembly.fault_control``): a command is applied
under the same lock as every ``transmit``, so it holds for the next message sent; each
change is logged and published on ``emulator/events`` (the world records it in the run's
``events.jsonl``).

As shard I of N (a router mesh, ``synform emulator --shard I/N --peer EP``) it delays only
the links into its own robots (``synform.assembly.shards``), subscribing the ``tx`` of
their senders across the mesh; it still builds every link so that it answers each fault
command as every other shard does, and its stats name its shard (readers merge them).

Its time base is its own monotonic clock, zero at the run's start as it sees it -- the
world's first pose publication, which also starts the agents -- so time windows of the link
models (e.g. a partition at 10 s) count from the run's start, as in the sim shell.
"""

from __future__ import annotations

import logging
import os
import shlex
import threading
import time
from dataclasses import dataclass

from synform import assembly, wire
from synform.assembly.fault_control import FaultControl
from synform.assembly.shards import owned_links
from synform.network_emulator.link_models import Link
from synform.runtime.delivery_scheduler import DeliveryScheduler
from synform.runtime.realtime import usage
from synform.runtime.transport import Bus, Publisher
from synform.scenario.schema import Scenario
from synform.sim_world.validity import Bounds

STATS_PERIOD_S = 1.0
# Test-only: "AT_S:FOR_S" stalls the delivery thread once, FOR_S at AT_S of the run's time,
# as a starved process would (docs/validity.md; tests/test_runtime_validity.py).
STALL_ENV = "SYNFORM_TEST_EMULATOR_STALL"
log = logging.getLogger("synform.emulator")


def parse_stall(text: str) -> tuple[float, float]:
    """``AT_S:FOR_S`` of :data:`STALL_ENV`; ValueError naming it if malformed."""
    try:
        at_s, for_s = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"{STALL_ENV}: expected AT_S:FOR_S, got {text!r}") from None
    if not (at_s >= 0 and 0 < for_s <= 60):
        raise ValueError(f"{STALL_ENV}: expected AT_S >= 0 and 0 < FOR_S <= 60, got {text!r}")
    return at_s, for_s


def ask_faults(bus: Bus, fleet: str, words: list[str], timeout_s: float) -> list[dict]:
    """Send one run-time fault command (``synform fault``'s words) to every emulator shard
    of ``fleet``; their decoded replies, one per shard that answered within ``timeout_s``.
    Raises :class:`synform.wire.WireError` for a malformed reply."""
    payload = wire.encode_fault_command(shlex.join(words))
    replies = bus.get(wire.key_emulator_faults(fleet), timeout_s, payload=payload)
    return [wire.decode_fault_reply(reply) for _, reply in replies]


@dataclass
class _Route:
    """One link and where its deliveries go."""

    link: Link
    out: Publisher
    relayed: int = 0  # published by the scheduler
    refused: int = 0  # the scheduler was full


class EmulatorRouter:
    def __init__(
        self,
        bus: Bus,
        scn: Scenario,
        seed: int | None = None,
        shard: tuple[int, int] = (1, 1),
        stall: tuple[float, float] | None = None,
    ) -> None:
        """``shard``: ``(I, N)``, this router's place in a mesh of ``N`` emulator routers
        (``synform.assembly.shards``): it delays only the links into its own robots.
        ``stall``: test-only, see :data:`STALL_ENV`."""
        self._stall = stall
        self.bus = bus
        self.scn = scn
        self.seed = scn.seed if seed is None else seed
        self.shard = shard
        fleet = scn.fleet
        self._t0 = time.monotonic()
        # Held for every transmit, fault command and stats read: a command takes effect for
        # the next message, and counters are read whole.
        self._lock = threading.Lock()
        # Every link is built, so that each shard checks and applies a fault command alike;
        # only the owned ones carry traffic.
        links = assembly.build_links(scn, self.seed)
        owned = owned_links(scn, *shard)
        self.faults = FaultControl(links, scn, owned)
        self.fault_commands = {"applied": 0, "refused": 0}
        self._routes: dict[str, list[_Route]] = {}
        for s, r in owned:
            route = _Route(links[s, r], bus.publisher(wire.key_rx(fleet, r, s)))
            self._routes.setdefault(s, []).append(route)
        # No spinning before each delivery: with N robots there are ~10·N delivery instants
        # a second, and 200 µs of yielding before each would cost a fifth of a core at N=100.
        self.scheduler = DeliveryScheduler(self._deliver, spin_s=0.0)
        self._window_mark = 0  # deliveries counted at the last periodic stats
        self._late_s = 1e-3 * Bounds.for_period(scn.period_s).delivery_error_ms_p99
        self._window = self.scheduler.lateness.summary_ms()  # the errors since the one before
        self._scenario_reply = wire.encode_scenario(scn.model_dump(mode="json"), os.getpid())
        self._stats_pub = bus.publisher(
            wire.key_emulator_stats(fleet), express=False, droppable=True
        )
        self._events_pub = bus.publisher(wire.key_emulator_events(fleet))
        # The data path before anything that answers: whoever got an answer from this
        # emulator (the scenario, its stats) finds its tx subscribed.
        # Only the senders of its own links: a tx travels to the emulators that delay it
        # and nowhere else (across a mesh, to the shards that own its links).
        for sender in sorted(self._routes):
            bus.subscribe(wire.key_tx(fleet, sender), self._on_tx)
        self._started = False
        # Only the start needs the world's pose publications: undeclared once started.
        self._pose_sub = bus.subscribe(
            f"{wire.key_prefix(fleet)}/world/pose/*", self._on_world_pose
        )
        bus.queryable(wire.key_scenario(fleet), self._on_scenario_query)
        bus.responder(wire.key_emulator_stats(fleet), lambda _: self._stats_payload())
        bus.responder(wire.key_emulator_faults(fleet), self._on_fault_command)
        bus.token(wire.key_alive(fleet, wire.emulator_name(*shard)))

    def _now_s(self) -> float:
        return time.monotonic() - self._t0

    def _on_world_pose(self, key: str, payload: bytes) -> None:
        """The first pose the world publishes fixes T = 0 from its true time ``t`` (0 at
        the start; later for an emulator restarted during the run, so link schedules keep
        counting from the run's start)."""
        if not self._started:
            now = time.monotonic()
            try:
                t_s = wire.decode_pose(payload).t_s
            except wire.WireError:
                return  # not a pose: wait for one
            self._t0, self._started = now - max(t_s, 0.0), True

    # -- data path ------------------------------------------------------------------------

    def _on_tx(self, key: str, payload: bytes) -> None:
        sent_s = self._now_s()
        for route in self._routes.get(wire.key_last(key), ()):
            self._transmit(route, sent_s, payload)

    def _transmit(self, route: _Route, sent_s: float, payload: bytes) -> None:
        """The one place a link's deliveries are decided and scheduled."""
        with self._lock:
            deliveries = route.link.transmit(sent_s, payload)
        for deliver_s, data in deliveries:
            if not self.scheduler.schedule(self._t0 + deliver_s, route, data):
                route.refused += 1

    def _deliver(self, route: _Route, payload: bytes) -> None:
        if self._stall is not None and self._started and self._now_s() >= self._stall[0]:
            (at_s, for_s), self._stall = self._stall, None
            log.warning("test stall: deliveries held %.2f s from %.2f s", for_s, at_s)
            time.sleep(for_s)
        route.out.put(payload)
        route.relayed += 1

    def _on_scenario_query(self, key: str, parameters: str) -> list[tuple[str, bytes]]:
        return [(wire.key_scenario(self.scn.fleet), self._scenario_reply)]

    # -- run-time faults -----------------------------------------------------------------

    def _on_fault_command(self, payload: bytes) -> bytes:
        """One command from ``synform fault`` (or anyone): applied, logged, answered."""
        text = ""
        try:
            text = wire.decode_fault_command(payload)
            reply = None
        except wire.WireError as exc:
            reply = {"ok": False, "command": "", "message": f"refused: {exc}", "error": str(exc)}
        with self._lock:
            now_s = self._now_s()
            if reply is None:
                reply = self.faults.execute(text, now_s)
            verb = reply["command"]
            changed = reply["ok"] and verb in ("set", "clear")
            if changed or not reply["ok"]:
                self.fault_commands["applied" if changed else "refused"] += 1
        if not reply["ok"]:
            log.warning("fault command %r %s", text, reply["message"])
        elif changed:
            log.info("fault command at %.3f s: %s", now_s, reply["message"])
        if changed and self.shard[0] == 1:  # every shard applied it alike: one record
            event = {"t_s": now_s, "event": f"fault_{verb}", "command": text,
                     "message": reply["message"], "links": reply["links"]}  # fmt: skip
            self._events_pub.put(wire.encode_fault_event(event))
        return wire.encode_fault_reply(reply)

    # -- statistics -----------------------------------------------------------------------

    def stats(self) -> dict:
        cpu_s, rss_mb = usage()
        routes = [r for rs in self._routes.values() for r in rs]
        with self._lock:
            t_s = self._now_s()
            links = self.faults.stats()
        return {
            "pid": os.getpid(),
            "cpu_s": cpu_s,
            "rss_mb": rss_mb,
            "t_s": t_s,
            "links": links,
            "relay": {r.link.name: {"relayed": r.relayed, "refused": r.refused} for r in routes},
            # Schema 1 requires it; a tx of a sender it has no link of never reaches it.
            "unknown_sender": 0,
            "pending": self.scheduler.pending,
            "lateness_ms": self.scheduler.lateness.summary_ms(),
            # Since the previous periodic stats: the world judges the run's validity per
            # window from it (docs/validity.md).
            "lateness_window_ms": self._window,
            "fault_commands": dict(self.fault_commands),
            "shard": wire.shard_text(*self.shard),
        }

    def _stats_payload(self) -> bytes:
        return wire.encode_emulator_stats(self.stats())

    def run(self, stop: threading.Event) -> dict:
        """Relay until ``stop`` is set; returns the final statistics."""
        self.scheduler.start()
        try:
            while not stop.wait(STATS_PERIOD_S):
                if self._started:
                    self._pose_sub.undeclare()
                late = self.scheduler.lateness
                mark, self._window_mark = self._window_mark, late.count
                self._window = late.summary_ms(since=mark, over_s=self._late_s)
                self._stats_pub.put(self._stats_payload())
        finally:
            self.scheduler.stop()
        return self.stats()
