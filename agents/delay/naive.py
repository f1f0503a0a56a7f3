"""§4.2's naive follower (F2): the latest message received, used as if it were current.

It takes the leader's state at sending time (``traj[0]``) from the message that arrived
last in this instant; with no message it keeps its previous command. Out-of-order
arrivals make it jump back and forth in time -- the instability the paper shows.
"""

from __future__ import annotations

from collections.abc import Sequence

from synform.agents.delay.source import LeaderEstimate, LeaderSource, Status
from synform.messages import Received


class NaiveLatest(LeaderSource):
    mode = "naive"

    def reset(self) -> None:
        """Nothing is kept between instants."""

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        if not inbox:
            return LeaderEstimate(None, Status.HOLD)
        m = inbox[-1].msg  # "the latest one": last to arrive
        return LeaderEstimate(m.traj[0].copy(), Status.FRESH, m.seq, 0.0, traj=m.traj)
