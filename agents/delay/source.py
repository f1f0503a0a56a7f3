"""The interface every delay/sync strategy implements, and what it returns."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from synform.messages import Received


class Status(StrEnum):
    FRESH = "fresh"  # the message meant for this instant was there
    PREDICTED = "predicted"  # it was missing: an older message's prediction stood in
    WAITING = "waiting"  # nothing usable has arrived yet (start-up)
    STALE = "stale"  # data existed but is too old to predict from: stop safely
    HOLD = "hold"  # naive mode only: no message this instant, keep the previous command
    STOPPING = "stopping"  # too old to extrapolate: the leader is assumed to glide to a stop


@dataclass(frozen=True, slots=True)
class DelayParams:
    """What a strategy knows about the link: bounds in *receiver* sampling periods."""

    dmin_steps: int  # D (eq. 20)
    dmax_steps: int  # D̄ (eq. 20)
    period_s: float  # δ
    max_ahead_steps: int  # furthest index along a leader trajectory it may evaluate
    max_drift_ppm: float = 200.0  # bound on the two clocks' relative rate (envelope only)
    stop_steps: float | None = None  # past max_ahead: glide to a stop over this many periods

    def __post_init__(self) -> None:
        assert 0 <= self.dmin_steps <= self.dmax_steps, "0 <= Dmin <= Dmax"
        assert self.max_ahead_steps >= self.dmax_steps, "the prediction must reach Dmax"


@dataclass(frozen=True, slots=True)
class SyncState:
    """What a clock-free strategy knows about the sender's step at this instant (telemetry)."""

    locked: bool  # the bounds pin the sender's step to less than one period
    width_s: float  # width of those bounds, in seconds
    drift_ppm: float  # estimated rate of the receiver's clock against the sender's, minus 1
    step_lo: float  # the claim: the sender's (fractional) step now lies in [step_lo, step_hi]
    step_hi: float


@dataclass(frozen=True, slots=True)
class LeaderEstimate:
    """The leader state to use at one sampling instant, and where it came from."""

    state: np.ndarray | None  # (x, y, θ, v, ω) or None when nothing usable exists
    status: Status
    seq: int | None = None  # seq of the message it was taken from
    ahead_steps: float = 0.0  # periods after that message's stime it was evaluated at
    idx: int | None = None  # the buffer index (Alg. 2/3's idx), where there is one
    syn_point: bool = False  # this instant was a syn point (Alg. 3)
    sync: SyncState | None = None  # modes that estimate the offset (envelope) report it here
    traj: np.ndarray | None = None  # the trajectory ``state`` was read from (the preview)


def reach_status(status: Status, state: np.ndarray | None, ahead: float, p: DelayParams) -> Status:
    """``status`` unless the state lies beyond the prediction's reach: stale or stopping."""
    if state is None:
        return Status.STALE
    return Status.STOPPING if ahead > p.max_ahead_steps else status


class LeaderSource:
    """Base: counters and epoch handling; subclasses implement :meth:`_tick`.

    Counters (all cumulative): ``received``, ``late`` (its slot was already used),
    ``early`` (beyond the buffer), ``duplicate``, ``miss`` (slot empty at its instant),
    ``stale``, ``stopping`` (past the reach, gliding), ``epoch_change``, ``syn_points``,
    ``old_epoch``.
    """

    mode = "abstract"

    def __init__(self, params: DelayParams) -> None:
        self.params = params
        self.counters: Counter[str] = Counter()
        self._epoch: int | None = None
        self._retired: list[int] = []

    @property
    def epoch(self) -> int | None:
        """The sender's epoch whose messages the estimates come from (None: none yet)."""
        return self._epoch

    @property
    def retired(self) -> int:
        """How many retired epochs are remembered (bounded: the last eight)."""
        return len(self._retired)

    def tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        """One sampling instant: ``inbox`` holds what arrived since the previous one."""
        fresh: list[Received] = []
        for rec in inbox:
            ep = rec.msg.epoch
            if ep in self._retired:
                self.counters["old_epoch"] += 1
                continue
            if ep != self._epoch:
                if self._epoch is not None:
                    # The sender restarted: its seq numbers restarted too. Start over.
                    self.counters["epoch_change"] += 1
                    self._retired = [*self._retired[-7:], self._epoch]
                    self.reset()
                    fresh = [r for r in fresh if r.msg.epoch == ep]
                self._epoch = ep
            fresh.append(rec)
        self.counters["received"] += len(fresh)
        est = self._tick(step, local_time_s, fresh)
        if est.status is Status.PREDICTED:
            self.counters["miss"] += 1
        elif est.status is Status.STALE:
            self.counters["stale"] += 1
        elif est.status is Status.STOPPING:
            self.counters["stopping"] += 1
        if est.syn_point:
            self.counters["syn_points"] += 1
        return est

    def reset(self) -> None:
        """Forget all alignment (new sender epoch)."""
        raise NotImplementedError

    def _tick(self, step: int, local_time_s: float, inbox: list[Received]) -> LeaderEstimate:
        raise NotImplementedError
