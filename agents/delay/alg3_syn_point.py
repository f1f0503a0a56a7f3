"""Alg. 3: syn points (Definition 1) align ``MsgBuf[3·D̄+1]`` without trusting any clock.

As written in the paper: the first message is assumed to have zero delay and is stored
``2·D̄`` slots ahead of ``idx`` (conservative: nothing is used before it can have
arrived). A sampling instant is a syn point when the seqs received in it span exactly
``D̄ − D`` (line 17); then the oldest of them had the maximum delay D̄ (Theorem 2,
Lemma 1), so it is the message meant for now and ``idx`` jumps to it (line 18).

The ±1-period ambiguity (docs/sync.md): the two robots sample at different phases, so
"sent D̄ periods ago" holds only to within a period. At a syn point the oldest message
left between D̄ and D̄ + 1 periods before this instant (exactly D̄ only if the phases
agree), so Alg. 3 lags its leader by the phase difference, in ``[0, δ)``, and never runs
ahead. Drift moves that difference; when it crosses a period the next syn point moves
``idx`` by one (``syn_shift``). A syn point that moves it further contradicts the bounds
(``syn_realign``: a delay outside ``[D, D̄]``, or a sender that jumped); both are taken.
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
        self._synced = False  # the alignment comes from a syn point, not the first guess

    def reset(self) -> None:
        super().reset()
        self._synced = False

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
            if self._synced and seq_min != self.seq_at_idx:
                moved = abs(seq_min - self.seq_at_idx)  # type: ignore[operator]
                self.counters["syn_shift" if moved == 1 else "syn_realign"] += 1
            self.idx, self.seq_at_idx, self._synced = idx_new, seq_min, True  # line 18
        for pos_i, m in placed:  # lines 8 / 11 (guarded; after line 18 so the
            self._store(pos_i, m)  # message that defined the syn point is kept)
        est = self._read(syn_point=syn)  # MsgBuf[idx] has the desired leader state
        self._advance()  # lines 19-20
        return est
