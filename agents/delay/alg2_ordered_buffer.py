"""Alg. 2: timing (eq. 21-22) and order (eq. 25) features place messages in ``MsgBuf[D̄+1]``.

Trusts that sender and receiver clocks agree: the first message's delay is measured from
its ``stime`` (eq. 21). With asynchronous clocks that measurement is wrong by the clock
offset and the follower tracks the wrong instant -- the motivation for Alg. 3.

The paper's gap: eq. 21 can give ``d_i > D̄`` (or ``< D``) although every delay is within
its bounds: it rounds the age of the message at the receiver's instant, and that instant
lies up to one period after the arrival (the two robots sample at different phases). Eq.
22's modulo then files a ``D̄ + 1`` as a zero delay, and the follower runs a whole ring
behind with every estimate fresh. Here ``d_i`` is clamped into ``[D, D̄]`` and counted
(``delay_above_bound``, ``delay_below_bound``; docs/sync.md, "Alg. 2 and Alg. 3 hold
their bounds").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from synform.agents.delay.msg_ring import RingSource
from synform.agents.delay.source import DelayParams, LeaderEstimate
from synform.messages import Received


class OrderedBuffer(RingSource):
    mode = "buffer"

    def __init__(self, params: DelayParams) -> None:
        super().__init__(params, size=params.dmax_steps + 1)

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        dmax, size, delta = self.params.dmax_steps, self.ring.size, self.params.period_s
        for rec in inbox:  # Alg. 2 line 3
            m = rec.msg
            if self.pos is None:  # line 4: the first message received
                d_i = math.floor((local_time_s - m.stime_s + 0.5 * delta) / delta)  # eq. 21
                d_i = self._clamp_delay(d_i)
                pos_i = (self.idx + dmax - d_i) % size  # eq. 22
                self.pos, self.seq = pos_i, m.seq  # lines 6-7
                self.seq_at_idx = m.seq - (pos_i - self.idx) % size
            else:
                pos_i = (self.pos + m.seq - self.seq) % size  # line 10
            self._store(pos_i, m)  # lines 8 / 11
        est = self._read()  # MsgBuf[idx] has the desired leader state
        self._advance()  # lines 12-13
        return est
