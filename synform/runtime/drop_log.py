"""Counted, rate-limited drops: bad input is counted per reason and logged at most once per
``DropLog.interval_s``, so a flood of garbage never floods the log or crashes a process.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from typing import TypeVar

from synform import wire

T = TypeVar("T")


class DropLog:
    """Counted drops with a rate-limited log line per reason (thread-safe enough: the
    counter increments are GIL-atomic and a lost log line is acceptable)."""

    interval_s = 5.0

    def __init__(self, log: logging.Logger) -> None:
        self.counts: Counter[str] = Counter()
        self._log = log
        self._last: dict[str, float] = {}

    def decoded(
        self,
        key: str,
        payload: bytes,
        decode: Callable[[bytes], T],
        owner: Callable[[T], str],
        malformed: str,
        wrong_owner: str,
    ) -> T | None:
        """``decode(payload)`` if it is valid and its ``owner`` is the key's last segment
        (the robot the key is about); otherwise a drop counted as ``malformed`` or
        ``wrong_owner``, and None."""
        try:
            obj = decode(payload)
        except wire.WireError as exc:
            self.drop(malformed, f"{key}: {exc}")
            return None
        if owner(obj) != wire.key_last(key):
            self.drop(wrong_owner, f"{owner(obj)!r} on {key}")
            return None
        return obj

    def drop(self, reason: str, detail: str = "") -> None:
        self.counts[reason] += 1
        now = time.monotonic()
        if now - self._last.get(reason, -math.inf) >= self.interval_s:
            self._last[reason] = now
            n = self.counts[reason]
            self._log.warning(
                "dropped (%s, %d so far)%s", reason, n, f": {detail}" if detail else ""
            )
