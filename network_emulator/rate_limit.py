"""Per-link rate limit: a token bucket, as the equivalent GCRA (virtual scheduling).

``msgs_per_s`` tokens a second, at most ``burst`` stored. A message that finds no token
waits for one if fewer than ``queue`` messages are already waiting, else it is dropped;
``queue = 0`` polices (every excess message is dropped, none is delayed).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

TIME_EPS_S = 1e-9  # times closer than the sim's event resolution (1 ns) count as equal


@dataclass(frozen=True)
class RateLimit:
    msgs_per_s: float  # sustained rate
    burst: int = 1  # tokens stored at most
    queue: int = 0  # messages that may wait for a token (0: police)


@dataclass
class TokenBucket:
    """The bucket's state; the parameters come with each call (they may change at run time)."""

    tat_s: float = -math.inf  # theoretical arrival time of the next conforming message
    waiting_s: deque[float] = field(default_factory=deque)  # departures not yet reached

    def admit(self, t_s: float, rate: RateLimit) -> float | None:
        """When a message arriving at ``t_s`` may leave, or None when it is dropped."""
        interval_s = 1.0 / rate.msgs_per_s
        while self.waiting_s and self.waiting_s[0] <= t_s:
            self.waiting_s.popleft()
        depart_s = max(t_s, self.tat_s - (rate.burst - 1) * interval_s)
        if depart_s <= t_s + TIME_EPS_S:  # a token is due now, up to rounding
            depart_s = t_s
        else:
            if len(self.waiting_s) >= rate.queue:
                return None
            self.waiting_s.append(depart_s)
        self.tat_s = max(self.tat_s, t_s) + interval_s
        return depart_s
