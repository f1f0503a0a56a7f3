"""Timed delivery: call ``deliver(target, payload)`` at given monotonic times, precisely.

One dedicated thread owns a heap of pending deliveries. It waits on a condition until
``SPIN_S`` before the earliest one (a new earlier item wakes it), then yields until the
instant (``synform.realtime.sleep_until``), then delivers everything due. Every delivery's
error -- actual minus intended time, measured just before ``deliver`` -- goes into a
bounded log, so the scheduler can be benchmarked on its own with any ``deliver``.
Knows nothing about Zenoh or links.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from synform.runtime.realtime import SPIN_S, sleep_until


class LatenessLog:
    """The last ``size`` delivery errors (seconds) and their count."""

    def __init__(self, size: int = 100_000) -> None:
        self._buf = np.zeros(size)
        self._n = 0

    def add(self, late_s: float) -> None:
        self._buf[self._n % self._buf.size] = late_s
        self._n += 1

    @property
    def count(self) -> int:
        """Errors added so far (a mark for :meth:`summary_ms`'s ``since``)."""
        return self._n

    def summary_ms(
        self, since: int = 0, over_s: float | None = None
    ) -> dict[str, float | int | None]:
        """``n`` and p50/p99/max in ms of the errors added after the first ``since`` (of
        those still retained); ``n`` counts all of them. With ``over_s``, also ``over``:
        how many of the retained ones exceed it."""
        kept = min(self._n - since, self._buf.size)
        idx = np.arange(self._n - kept, self._n) % self._buf.size
        vals = self._buf[idx] * 1e3
        over = {} if over_s is None else {"over": int(np.count_nonzero(vals > 1e3 * over_s))}
        if vals.size == 0:
            return {"n": 0, "p50": None, "p99": None, "max": None, **over}
        p50, p99 = np.percentile(vals, [50, 99])
        n = self._n - since
        return {"n": n, "p50": float(p50), "p99": float(p99), "max": float(vals.max()), **over}


class DeliveryScheduler:
    """Bounded (``max_pending``); :meth:`schedule` refuses beyond it and counts the refusal."""

    def __init__(
        self,
        deliver: Callable[[Any, bytes], None],
        clock: Callable[[], float] = time.monotonic,
        max_pending: int = 200_000,
        history: int = 100_000,
        spin_s: float = SPIN_S,
    ) -> None:
        """``spin_s``: how long before each delivery the thread stops sleeping and yields
        (precision for CPU: 0 sleeps all the way, a few tens of µs later)."""
        self._deliver = deliver
        self._spin_s = spin_s
        self._clock = clock
        self._max_pending = max_pending
        self._heap: list[tuple[float, int, Any, bytes]] = []
        self._order = itertools.count()  # FIFO among equal times
        self._cond = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="delivery", daemon=True)
        self.lateness = LatenessLog(history)
        self.delivered = 0
        self.refused = 0  # the heap was full
        self.failed = 0  # deliver raised
        self.discarded = 0  # still pending at stop

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self.discarded = len(self._heap)
            self._heap.clear()
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join()

    @property
    def pending(self) -> int:
        return len(self._heap)

    def schedule(self, at_s: float, target: Any, payload: bytes) -> bool:
        """Deliver ``payload`` to ``target`` at monotonic time ``at_s`` (thread-safe)."""
        with self._cond:
            if len(self._heap) >= self._max_pending:
                self.refused += 1
                return False
            wake = not self._heap or at_s < self._heap[0][0]
            heapq.heappush(self._heap, (at_s, next(self._order), target, payload))
            if wake:
                self._cond.notify()
        return True

    def _next_due(self) -> float | None:
        """Block until the earliest item is within ``spin_s``; its time (None: stopping)."""
        with self._cond:
            while not self._stopping:
                if not self._heap:
                    self._cond.wait()
                    continue
                at = self._heap[0][0]
                rest = at - self._clock() - self._spin_s
                if rest <= 0:
                    return at
                self._cond.wait(rest)
            return None

    def _pop_due(self, now: float) -> list[tuple[float, int, Any, bytes]]:
        with self._cond:
            due = []
            while self._heap and self._heap[0][0] <= now:
                due.append(heapq.heappop(self._heap))
            return due

    def _run(self) -> None:
        while True:
            at = self._next_due()
            if at is None:
                return
            sleep_until(at, self._clock, self._spin_s)
            for at_s, _, target, payload in self._pop_due(self._clock()):
                self.lateness.add(self._clock() - at_s)
                try:
                    self._deliver(target, payload)
                except Exception:  # a failing sink must not stop every other link
                    self.failed += 1
                    continue
                self.delivered += 1
