"""``synform up --chaos``: inject a plan's process and clock faults into the running fleet.

One thread walks the plan (``synform.scenario.chaos_plan``) on the run's true time -- read from the
world's pose publications (their ``t``; monitors may use it), extrapolated on this host's
monotonic clock between them, so it keeps counting while the emulator or world is down:

* kill: SIGKILL the child, start it again ``down_s`` later; the fault is over when its
  liveliness token is back;
* clock: put a ``clock_fault`` on ``control/clock/<robot>``;
* flood: a second thread puts garbage (``garbage``) round-robin on every key.

Every fault is put on ``chaos/events`` at its start and end, and all of them again every
second (the world keeps each once), so a world that was cut off by an emulator restart
still gets the whole record -- as does a restarted world, which resumes the run from its
checkpoint (docs/reliability.md): the faults it missed while down come with the next
round.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import random
import threading
import time
from collections.abc import Callable

from synform import wire
from synform.runtime.supervisor import Supervisor
from synform.runtime.transport import Bus
from synform.scenario.chaos_plan import (
    ChaosPlan,
    ClockFault,
    Fault,
    FloodFault,
    KillFault,
)
from synform.scenario.schema import Scenario
from synform.wire.garbage import decoders, garbage, templates

log = logging.getLogger("synform.up.chaos")
POLL_S = 0.05
REPUBLISH_S = 1.0


class ChaosRunner:
    def __init__(
        self,
        plan: ChaosPlan,
        scn: Scenario,
        sup: Supervisor,
        bus: Bus,
        is_alive: Callable[[str], bool],
    ) -> None:
        self.plan, self.scn, self.sup, self.bus, self.is_alive = plan, scn, sup, bus, is_alive
        fleet = scn.fleet
        self._anchor: tuple[float, float] | None = None  # (true time, monotonic) of a pose
        root = scn.order()[0]
        bus.subscribe(wire.key_pose(fleet, root), self._on_pose)
        self._events_pub = bus.publisher(wire.key_chaos(fleet))
        self._clock_pubs = {
            rid: bus.publisher(wire.key_clock_control(fleet, rid)) for rid in scn.robots
        }
        self._decoders = decoders(fleet, list(scn.robots), scn.links)
        self._flood_pubs = {
            k: bus.publisher(k, express=False, droppable=True) for k in self._decoders
        }
        self._events: list[bytes] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.injected = 0

    def _on_pose(self, key: str, payload: bytes) -> None:
        try:
            t_s = wire.decode_pose(payload).t_s
        except wire.WireError:
            return  # garbage (perhaps our own flood)
        self._anchor = (t_s, time.monotonic())

    def true_s(self) -> float | None:
        a = self._anchor
        return None if a is None else a[0] + time.monotonic() - a[1]

    # -- the plan ------------------------------------------------------------------------

    def start(self) -> None:
        t = threading.Thread(target=self._run, name="chaos", daemon=True)
        t.start()
        self._threads.append(t)

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)

    def _event(self, i: int, f: Fault, phase: str) -> None:
        t_s = self.true_s() or 0.0
        self._events.append(
            wire.encode_chaos_event(i, f.kind, f.target, t_s, phase, self.plan.hold_s)
        )
        self._events_pub.put(self._events[-1])
        log.warning("chaos: fault %d %s %s: %s at %.2f s", i, f.kind, f.target, phase, t_s)

    def _run(self) -> None:
        order = itertools.count()
        todo: list[tuple[float, int, Callable[[], float | None]]] = []
        for i, f in enumerate(self.plan.fault):
            heapq.heappush(todo, (f.at_s, next(order), lambda i=i, f=f: self._inject(i, f)))
        next_republish = time.monotonic() + REPUBLISH_S
        while not self._stop.wait(POLL_S):
            if time.monotonic() >= next_republish:
                next_republish += REPUBLISH_S
                for ev in self._events:
                    self._events_pub.put(ev)
            now = self.true_s()
            while now is not None and todo and todo[0][0] <= now:
                _, _, action = heapq.heappop(todo)
                again = action()
                if again is not None:  # the action continues at that true time
                    heapq.heappush(todo, (again, next(order), action))

    def _inject(self, i: int, f: Fault) -> float | None:
        self.injected += 1
        self._event(i, f, "start")
        if isinstance(f, ClockFault):
            self._clock_pubs[f.target].put(wire.encode_clock_fault(f.target, f.step_s, f.drift_ppm))
            self._event(i, f, "end")
            return None
        if isinstance(f, FloodFault):
            t = threading.Thread(target=self._flood, args=(i, f), name="flood", daemon=True)
            t.start()
            self._threads.append(t)
            return None
        self.sup.kill(f.target)
        self._pending_restart(i, f)
        return None

    def _pending_restart(self, i: int, f: KillFault) -> None:
        """Respawn after ``down_s``, then wait for the token (a thread of its own, so
        other faults keep their times)."""

        def restart() -> None:
            if self._stop.wait(f.down_s):
                return
            self.sup.respawn_later(f.target)
            token = f"agent/{f.target}" if f.target in self.scn.robots else f.target
            while not self._stop.wait(POLL_S):
                if self.is_alive(token):
                    self._event(i, f, "end")
                    return

        t = threading.Thread(target=restart, name=f"restart-{f.target}", daemon=True)
        t.start()
        self._threads.append(t)

    def _flood(self, i: int, f: FloodFault) -> None:
        rng = random.Random(self.plan.seed * 1_000_003 + i)
        valid = {rid: templates(rid) for rid in self.scn.robots}
        keys = list(self._decoders)
        period_s = 1.0 / f.rate_hz
        end = time.monotonic() + f.for_s
        n = 0
        next_s = time.monotonic()
        while not self._stop.is_set() and (now := time.monotonic()) < end:
            key = keys[n % len(keys)]
            decode = self._decoders[key]
            rid = wire.key_last(key)
            template = valid.get(rid, valid[self.scn.order()[0]])[decode]
            self._flood_pubs[key].put(garbage(rng, decode, template))
            n += 1
            next_s += period_s
            if next_s > now:
                time.sleep(next_s - now)
        self.flooded = n
        self._event(i, f, "end")
