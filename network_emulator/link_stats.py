"""Per-link counters and a delay histogram, as a plain dict ready to serialize.

Invariant: ``sent = delivered - duplicated + dropped``, where ``dropped`` is the sum of
``dropped_partition``, ``dropped_rate`` and ``dropped_loss``.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

MAX_BINS = 10_000  # histogram bins kept; longer delays count as overflow


LINK_COUNTERS = (  # every counter of a link, in the order stats and tables show them
    "sent",
    "delivered",
    "dropped",  # = dropped_partition + dropped_rate + dropped_loss
    "dropped_partition",
    "dropped_rate",
    "dropped_loss",
    "duplicated",
    "corrupted",
    "queued",
    "beyond_dmax",
)


@dataclass
class LinkStats:
    bin_s: float  # histogram bin width
    dmax_s: float  # delays above it count as beyond_dmax
    sent: int = 0
    delivered: int = 0
    dropped_partition: int = 0
    dropped_rate: int = 0
    dropped_loss: int = 0
    duplicated: int = 0
    corrupted: int = 0
    queued: int = 0  # held back by the rate limit, then delivered
    beyond_dmax: int = 0
    overflow: int = 0
    delay_sum_s: float = 0.0
    delay_min_s: float = math.inf
    delay_max_s: float = 0.0
    bins: Counter[int] = field(default_factory=Counter)

    def delivered_after(self, delay_s: float) -> None:
        """Count one delivered copy and its delay (delivery minus send time)."""
        self.delivered += 1
        self.delay_sum_s += delay_s
        self.delay_min_s = min(self.delay_min_s, delay_s)
        self.delay_max_s = max(self.delay_max_s, delay_s)
        if delay_s > self.dmax_s + 1e-9:
            self.beyond_dmax += 1
        k = math.floor(delay_s / self.bin_s + 1e-9)
        if k < MAX_BINS:
            self.bins[k] += 1
        else:
            self.overflow += 1

    @property
    def dropped(self) -> int:
        return self.dropped_partition + self.dropped_rate + self.dropped_loss

    def as_dict(self) -> dict:
        return {
            **{c: getattr(self, c) for c in LINK_COUNTERS},
            "delay_s": {
                "min": self.delay_min_s if self.delivered else None,
                "mean": self.delay_sum_s / self.delivered if self.delivered else None,
                "max": self.delay_max_s if self.delivered else None,
            },
            "delay_hist": {
                "bin_s": self.bin_s,
                "bins": [[round(k * self.bin_s, 12), n] for k, n in sorted(self.bins.items())],
                "overflow": self.overflow,
            },
        }
