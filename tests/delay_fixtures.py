"""Hand-built leader messages whose predicted x encodes the sender step they are for.

The leader drives straight along x at 1 m/s with δ = 0.1 s, so a state's ``x / δ`` is the
sender step it describes: an estimate "for now" at receiver step r has ``x / δ == r``
when the two step counters are aligned.

:func:`arrivals` aligns the sender's and receiver's step grids exactly (one clock, whole-
period delays); :func:`timed_link` runs the two on their own clocks (a sampling-phase
offset, drift, wall-clock steps) with any delays (:func:`jittered`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from synform.agents.clock import SkewedClock, first_tick_mono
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


@dataclass(frozen=True)
class TimedTick:
    """One receiver instant of a :func:`timed_link`: what the shells pass to ``tick``."""

    step: int
    t_s: float  # true time of the instant
    local_s: float  # the receiver's wall clock at it
    inbox: list[Received]
    sender_step: float  # the sender's true (fractional) step at ``t_s``: the ground truth


def timed_link(
    n_ticks: int,
    delay_s: Callable[[int], float],
    sender: SkewedClock | None = None,
    receiver: SkewedClock | None = None,
    rows: int = 16,
) -> list[TimedTick]:
    """A leader -> follower link on real clocks, as the sim shell runs it.

    Each robot samples when its wall clock crosses a multiple of δ (so a clock offset is
    also a sampling phase) and its oscillator paces the rest (drift); message ``seq`` leaves
    at the sender's instant ``seq``, stamped on its wall clock, and arrives ``delay_s(seq)``
    of true time later, in the first receiver instant at or after it, stamped on the
    receiver's oscillator (time since its instant 0). ``x / δ`` of a state is still the
    sender step it describes.
    """
    sender, receiver = sender or SkewedClock(), receiver or SkewedClock()
    m0_s, m0_r = first_tick_mono(sender, PERIOD, 0.0), first_tick_mono(receiver, PERIOD, 0.0)
    tick_r = [receiver.true_at_mono(m0_r + r * PERIOD) for r in range(n_ticks)]
    arrivals: list[tuple[float, Received]] = []
    seq = 0
    while (t_send := sender.true_at_mono(m0_s + seq * PERIOD)) <= tick_r[-1]:
        msg = leader_msg(seq, rows)
        msg = StateMsg(msg.sender, 0, seq, sender.local(t_send), PERIOD, msg.traj)
        t_arr = t_send + delay_s(seq)
        arrivals.append((t_arr, Received(msg, receiver.mono(t_arr) - m0_r)))
        seq += 1
    arrivals.sort(key=lambda a: a[0])
    out, i = [], 0
    for r, t in enumerate(tick_r):
        inbox = []
        # Deliveries before ticks at equal integer nanoseconds, as in the sim shell.
        while i < len(arrivals) and round(arrivals[i][0] * 1e9) <= round(t * 1e9):
            inbox.append(arrivals[i][1])
            i += 1
        u = (sender.mono(t) - m0_s) / PERIOD
        out.append(TimedTick(r, t, receiver.local(t), inbox, u))
    return out


def jittered(seed: int, dmin_s: float, dmax_s: float) -> Callable[[int], float]:
    """Delays uniform in [dmin_s, dmax_s], fixed per seq by ``seed``."""
    rng = np.random.default_rng(seed)
    table: dict[int, float] = {}

    def delay(seq: int) -> float:
        while seq not in table:
            table[len(table)] = float(rng.uniform(dmin_s, dmax_s))
        return table[seq]

    return delay
