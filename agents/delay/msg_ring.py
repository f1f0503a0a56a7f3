"""The ordered message buffer ``MsgBuf`` shared by Alg. 2 and Alg. 3.

The paper's buffer is a plain ring indexed by ``idx``. Here every slot also remembers the
``seq`` it holds, and the buffer tracks ``seq_at_idx``, the seq the slot under ``idx``
must hold at this instant. That turns the paper's silent failure modes into named events:

* a message whose instant has passed (``late``) or that lies beyond the ring (``early``)
  is dropped and counted, never written over a live slot;
* a slot that does not hold ``seq_at_idx`` when its instant comes is a ``miss``: the
  newest older message stands in, its prediction evaluated further ahead (its trajectory
  covers ``max_ahead_steps``); if none reaches that far the estimate is ``stale``.
"""

from __future__ import annotations

from collections.abc import Sequence

from synform.agents.delay.prediction import state_ahead
from synform.agents.delay.source import (
    DelayParams,
    LeaderEstimate,
    LeaderSource,
    Status,
    reach_status,
)
from synform.messages import Received, StateMsg


class MsgRing:
    """``size`` slots, each holding one message and remembering its seq."""

    def __init__(self, size: int) -> None:
        assert size >= 1
        self.size = size
        self._slots: list[StateMsg | None] = [None] * size

    def put(self, pos: int, msg: StateMsg) -> None:
        self._slots[pos % self.size] = msg

    def at(self, pos: int) -> StateMsg | None:
        return self._slots[pos % self.size]

    def newest_not_after(self, seq: int) -> StateMsg | None:
        """The held message with the largest seq ≤ ``seq`` (the best stand-in)."""
        best: StateMsg | None = None
        for m in self._slots:
            if m is not None and m.seq <= seq and (best is None or m.seq > best.seq):
                best = m
        return best

    def clear(self) -> None:
        self._slots = [None] * self.size


class RingSource(LeaderSource):
    """Common machinery of Alg. 2 and 3: guarded insertion and reading at ``idx``.

    Invariant: ``(pos_of(seq) - idx) ≡ (seq - seq_at_idx)  (mod size)`` for every held
    message -- the paper's position formula and the seq tags always agree.
    """

    def __init__(self, params: DelayParams, size: int) -> None:
        super().__init__(params)
        self.ring = MsgRing(size)
        self.idx = 0
        self.seq_at_idx: int | None = None  # None until the first message aligned the ring
        self.pos: int | None = None  # the paper's pos and seq: where the first message went
        self.seq: int | None = None

    def reset(self) -> None:
        self.ring.clear()
        self.seq_at_idx = self.pos = self.seq = None

    @property
    def lead_steps(self) -> int:
        """The message meant for "now" is the one sent D̄ periods ago: use its traj[D̄]."""
        return self.params.dmax_steps

    def _clamp_delay(self, d_i: int) -> int:
        """A delay in periods (eq. 21) held to ``[D, D̄]``; a reading outside is counted."""
        p = self.params
        if d_i > p.dmax_steps:
            self.counters["delay_above_bound"] += 1
            return p.dmax_steps
        if d_i < p.dmin_steps:
            self.counters["delay_below_bound"] += 1
            return p.dmin_steps
        return d_i

    def _store(self, pos: int, msg: StateMsg) -> None:
        assert self.seq_at_idx is not None
        ahead = msg.seq - self.seq_at_idx
        if ahead < 0:
            self.counters["late"] += 1
            return
        if ahead >= self.ring.size:
            self.counters["early"] += 1
            return
        assert (pos - self.idx) % self.ring.size == ahead % self.ring.size, "MsgBuf invariant"
        held = self.ring.at(pos)
        if held is not None and held.seq == msg.seq:
            self.counters["duplicate"] += 1
            return
        self.ring.put(pos, msg)

    def _read(self, syn_point: bool = False) -> LeaderEstimate:
        """The estimate at this instant from ``MsgBuf[idx]`` (or its stand-in)."""
        p = self.params
        if self.seq_at_idx is None:
            return LeaderEstimate(None, Status.WAITING, idx=self.idx, syn_point=syn_point)
        want = self.seq_at_idx
        msg = self.ring.at(self.idx)
        status = Status.FRESH
        if msg is None or msg.seq != want:
            msg = self.ring.newest_not_after(want)
            status = Status.PREDICTED
        if msg is None:
            return LeaderEstimate(None, Status.WAITING, idx=self.idx, syn_point=syn_point)
        ahead = self.lead_steps + (want - msg.seq)
        state = state_ahead(msg.traj, ahead, p.period_s, p.max_ahead_steps, p.stop_steps)
        status = reach_status(status, state, ahead, p)
        return LeaderEstimate(state, status, msg.seq, ahead, self.idx, syn_point, traj=msg.traj)

    def _advance(self) -> None:
        """End of the sampling instant: ``idx ← (idx + 1) mod size``."""
        self.idx = (self.idx + 1) % self.ring.size
        if self.seq_at_idx is not None:
            self.seq_at_idx += 1

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        raise NotImplementedError
