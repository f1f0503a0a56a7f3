"""Alg. 3: syn points (Definition 1) align ``MsgBuf[3·D̄+1]`` without trusting any clock.

As written in the paper: the first message is assumed to have zero delay and is stored
``2·D̄`` slots ahead of ``idx`` (conservative: nothing is used before it can have
arrived). A sampling instant is a syn point when the seqs received in it span exactly
``D̄ − D`` (line 17); then the oldest of them had the maximum delay D̄ (Theorem 2,
Lemma 1), so it is the message meant for now and ``idx`` jumps to it (line 18).
"""

from __future__ import annotations

from collections.abc import Sequence

from synform.agents.delay.msg_ring import RingSource
from synform.agents.delay.source import DelayParams, LeaderEstimate
from synform.messages import Received


class SynPointBuffer(RingSource):
    mode = "syn_point"

    def __init__(self, params: DelayParams) -> None:
        super().__init__(params, size=3 * params.dmax_steps + 1)

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        dmin, dmax, size = self.params.dmin_steps, self.params.dmax_steps, self.ring.size
        seq_min, seq_max, idx_new = None, None, self.idx  # line 3
        placed = []
        for rec in inbox:  # line 4
            m = rec.msg
            if self.pos is None:  # lines 5-8: initialisation
                pos_i = (2 * dmax + self.idx) % size
                self.pos, self.seq = pos_i, m.seq
                self.seq_at_idx = m.seq - 2 * dmax
            else:
                pos_i = (self.pos + m.seq - self.seq) % size  # line 10
            placed.append((pos_i, m))
            if seq_min is None or m.seq < seq_min:  # lines 12-14
                seq_min, idx_new = m.seq, pos_i
            if seq_max is None or m.seq > seq_max:  # lines 15-16
                seq_max = m.seq
        syn = seq_min is not None and seq_max - seq_min == dmax - dmin  # line 17
        if syn:
            self.idx, self.seq_at_idx = idx_new, seq_min  # line 18
        for pos_i, m in placed:  # lines 8 / 11 (guarded; after line 18 so the
            self._store(pos_i, m)  # message that defined the syn point is kept)
        est = self._read(syn_point=syn)  # MsgBuf[idx] has the desired leader state
        self._advance()  # lines 19-20
        return est
