"""Hand-built leader messages whose predicted x encodes the sender step they are for.

The leader drives straight along x at 1 m/s with δ = 0.1 s, so a state's ``x / δ`` is the
sender step it describes: an estimate "for now" at receiver step r has ``x / δ == r``
when the two step counters are aligned.
"""

from __future__ import annotations

import numpy as np

from synform.agents.delay import DelayParams
from synform.messages import Received, StateMsg

PERIOD = 0.1


def leader_msg(seq: int, rows: int = 16, stime_offset_s: float = 0.0, epoch: int = 0) -> StateMsg:
    k = np.arange(rows)
    traj = np.zeros((rows, 5))
    traj[:, 0] = (seq + k) * PERIOD
    traj[:, 3] = 1.0
    return StateMsg("leader", epoch, seq, seq * PERIOD + stime_offset_s, PERIOD, traj)


def target_step(state: np.ndarray) -> float:
    return round(float(state[0] / PERIOD), 6)


def params(dmin: int = 0, dmax: int = 5, reach: int = 15) -> DelayParams:
    return DelayParams(dmin, dmax, PERIOD, reach)


def arrivals(
    delays: dict[int, int], epoch: int = 0, stime_offset_s: float = 0.0
) -> dict[int, list[Received]]:
    """{receiver step: inbox} for sender steps ``seq`` delayed by ``delays[seq]`` steps."""
    out: dict[int, list[Received]] = {}
    for seq, d in delays.items():
        out.setdefault(seq + d, []).append(
            Received(
                leader_msg(seq, stime_offset_s=stime_offset_s, epoch=epoch), (seq + d) * PERIOD
            )
        )
    return out
