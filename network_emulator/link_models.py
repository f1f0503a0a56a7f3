"""One directed link's per-message pipeline, seeded and pure: the sim shell and the emulator
process share it (``docs/network.md``).

A :class:`Link` turns "a message entered this link at true time t" into the list of
``(true delivery time, payload)`` copies that leave it (empty when dropped). It keeps no
clock of its own. For each message, in this order:

1. the delay is drawn (always, so the delay sequence does not depend on other faults);
2. partition: dropped; 3. rate limit: dropped, or held until a token frees it;
4. loss (Bernoulli / Gilbert–Elliott): dropped;
5. bound violation: with probability p the delay becomes ``dmax_s + extra``;
6. duplication: a second copy with its own delay draw;
7. per copy: FIFO mode holds it until the previous delivery; corruption flips one bit.

Which configuration applies is decided by the send time: a link holds a schedule of
``(start_s, LinkParams)`` (the scenario's fault windows), replaced whole by run-time fault
commands (:meth:`Link.set_schedule`).
Each mechanism draws from its own generator (:func:`link_rng`), so one link's traffic
never changes another link's draws, and switching one fault on leaves the others' draws
where they were.
"""

from __future__ import annotations

import math
import zlib
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from synform.network_emulator.delay_models import DelayDist
from synform.network_emulator.link_stats import LinkStats
from synform.network_emulator.loss_models import LossModel
from synform.network_emulator.rate_limit import RateLimit, TokenBucket

# Generator streams of a link; 0 is the delay stream (the only one before faults existed).
STREAM_DELAY, STREAM_LOSS, STREAM_DUPLICATE, STREAM_CORRUPT, STREAM_VIOLATION = range(5)


def link_name(sender: str, receiver: str) -> str:
    return f"{sender}->{receiver}"


def link_rng(
    seed: int, sender: str, receiver: str, stream: int = STREAM_DELAY
) -> np.random.Generator:
    """A generator private to one link, seed and stream (stable across processes and runs)."""
    key = [seed, zlib.crc32(link_name(sender, receiver).encode())]
    return np.random.default_rng(key if stream == STREAM_DELAY else [*key, stream])


def flip_bit(payload: bytes, rng: np.random.Generator) -> bytes:
    """``payload`` with one uniformly chosen bit inverted (netem's corruption)."""
    bit = int(rng.integers(len(payload) * 8))
    out = bytearray(payload)
    out[bit >> 3] ^= 1 << (bit & 7)
    return bytes(out)


@dataclass(frozen=True)
class LinkParams:
    """One link configuration, as models for the per-message path."""

    delay: DelayDist
    loss: LossModel | None = None
    duplicate: float = 0.0
    corrupt: float = 0.0
    violation_p: float = 0.0
    violation_extra: DelayDist | None = None
    rate: RateLimit | None = None
    fifo: bool = False
    partition: bool = False


class Link:
    """One directed link sender -> receiver: its schedule of setups, state and counters.

    Calls to :meth:`transmit` come in send order (the rate limit, FIFO mode and the
    Gilbert–Elliott state advance with them).
    """

    def __init__(
        self,
        sender: str,
        receiver: str,
        schedule: Sequence[tuple[float, LinkParams]],
        *,
        period_s: float,
        dmax_s: float,
        seed: int,
    ) -> None:
        self.sender, self.receiver = sender, receiver
        self.name = link_name(sender, receiver)
        self.period_s = period_s
        self.dmax_s = dmax_s
        self.stats = LinkStats(bin_s=period_s / 10, dmax_s=dmax_s)
        rng = [link_rng(seed, sender, receiver, k) for k in range(5)]
        self._rng_delay, self._rng_loss, self._rng_dup, self._rng_corrupt, self._rng_viol = rng
        self._bad = False  # Gilbert–Elliott channel state
        self._bucket = TokenBucket()
        self._last_delivery_s = -math.inf
        self.set_schedule(schedule)

    def set_schedule(self, schedule: Sequence[tuple[float, LinkParams]]) -> None:
        """Replace the schedule (sorted ``(start_s, params)``, the first at t = 0).

        Messages sent from now on see it; messages in flight keep their delivery time.
        """
        assert schedule and schedule[0][0] == 0.0, "a schedule starts at t = 0"
        compiled = ([s for s, _ in schedule], [p for _, p in schedule])
        self._compiled = compiled  # one assignment: a concurrent transmit sees old or new

    # -- the per-message path -------------------------------------------------------------

    def transmit(self, sent_true_s: float, payload: bytes) -> list[tuple[float, bytes]]:
        """Deliveries ``(true time, payload)`` of a message that entered at ``sent_true_s``.

        Empty when the message is dropped; payloads are byte-identical unless corrupted.
        """
        starts, params = self._compiled
        p = params[max(bisect_right(starts, sent_true_s) - 1, 0)]
        st = self.stats
        st.sent += 1
        d = p.delay.sample(self._rng_delay)
        if p.partition:
            st.dropped_partition += 1
            return []
        depart_s = sent_true_s
        if p.rate is not None:
            admitted = self._bucket.admit(sent_true_s, p.rate)
            if admitted is None:
                st.dropped_rate += 1
                return []
            if admitted > sent_true_s:
                st.queued += 1
            depart_s = admitted
        if p.loss is not None:
            lost, self._bad = p.loss.lost(self._rng_loss, self._bad)
            if lost:
                st.dropped_loss += 1
                return []
        if p.violation_p and self._rng_viol.random() < p.violation_p:
            d = self.dmax_s + p.violation_extra.sample(self._rng_viol)  # type: ignore[union-attr]
        delays = [d]
        if p.duplicate and self._rng_dup.random() < p.duplicate:
            delays.append(p.delay.sample(self._rng_dup))
            st.duplicated += 1
        out = []
        for delay_s in delays:
            assert delay_s >= 0.0, "delay models never yield negative delays"
            t = depart_s + delay_s
            if p.fifo:
                t = max(t, self._last_delivery_s)
            self._last_delivery_s = max(self._last_delivery_s, t)
            data = payload
            if p.corrupt and self._rng_corrupt.random() < p.corrupt and payload:
                data = flip_bit(payload, self._rng_corrupt)
                st.corrupted += 1
            st.delivered_after(t - sent_true_s)
            out.append((t, data))
        return out
