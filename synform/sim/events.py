"""The discrete-event queue of the virtual-time shell.

Event times are integer nanoseconds, so exact ties (a delay of exactly k periods between
two robots sharing a clock) stay exact. At equal times events come out by kind --
injected faults first, then deliveries, ticks, ground-truth samples -- then in insertion
order.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator

FAULT, DELIVER, TICK, SAMPLE = 0, 1, 2, 3  # event kinds, in their order at equal times
NS = 1_000_000_000


def to_ns(t_s: float) -> int:
    return round(t_s * NS)


class EventQueue:
    """Events ``(t_s, kind, item)`` in time order, up to and including ``end_s``."""

    def __init__(self, end_s: float) -> None:
        self._end_ns = to_ns(end_s)
        self._heap: list[tuple[int, int, int, object]] = []
        self._order = itertools.count()

    def push(self, t_s: float, kind: int, item: object) -> None:
        heapq.heappush(self._heap, (to_ns(t_s), kind, next(self._order), item))

    def __iter__(self) -> Iterator[tuple[float, int, object]]:
        while self._heap:
            t_ns, kind, _, item = heapq.heappop(self._heap)
            if t_ns > self._end_ns:
                return
            yield t_ns / NS, kind, item
