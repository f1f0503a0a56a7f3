"""§3.2's delay-free framework (Fig. 4): the newest message is taken as current.

Meant for links without delay and robots with one clock (paper §4.1). The newest seq
received so far is evaluated at the instant the receiver's clock says it is now
(eq. 21 rounding), so a message one period old still gives the state for now.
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


class DelayFree(LeaderSource):
    mode = "none"

    def __init__(self, params: DelayParams) -> None:
        super().__init__(params)
        self._newest: StateMsg | None = None

    def reset(self) -> None:
        self._newest = None

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        for rec in inbox:
            if self._newest is None or rec.msg.seq > self._newest.seq:
                self._newest = rec.msg
        m = self._newest
        if m is None:
            return LeaderEstimate(None, Status.WAITING)
        p = self.params
        ahead = float(max(0, round((local_time_s - m.stime_s) / p.period_s)))
        state = state_ahead(m.traj, ahead, p.period_s, p.max_ahead_steps, p.stop_steps)
        status = reach_status(Status.FRESH, state, ahead, p)
        return LeaderEstimate(state, status, m.seq, ahead, traj=m.traj)
