"""Message loss, decided once per message entering a link (``docs/network.md``, "Loss").

Both models carry one bit of state, "the channel is in its bad state", owned by the link
so that a run-time change of parameters keeps the channel where it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class LossModel(Protocol):
    def lost(self, rng: np.random.Generator, bad: bool) -> tuple[bool, bool]:
        """(this message is lost, the channel is bad for the next one)."""
        ...


@dataclass(frozen=True)
class BernoulliLoss:
    """Independent loss with probability ``p``; the channel state is left alone."""

    p: float

    def lost(self, rng: np.random.Generator, bad: bool) -> tuple[bool, bool]:
        return bool(rng.random() < self.p), bad


@dataclass(frozen=True)
class GilbertElliottLoss:
    """Two-state Markov channel, netem's ``loss gemodel p r 1-h 1-k``.

    A message is lost with the probability of the state it finds (``loss_bad`` = 1-h,
    ``loss_good`` = 1-k); then the channel moves good -> bad with ``p``, bad -> good
    with ``r``. Two uniforms per message, as netem draws them.
    """

    p: float
    r: float
    loss_bad: float
    loss_good: float

    def lost(self, rng: np.random.Generator, bad: bool) -> tuple[bool, bool]:
        u_loss, u_move = rng.random(2)
        if bad:
            return bool(u_loss < self.loss_bad), not u_move < self.r
        return bool(u_loss < self.loss_good), bool(u_move < self.p)

    @property
    def bad_fraction(self) -> float:
        """Stationary share of messages that find the channel bad, p / (p + r)."""
        return self.p / (self.p + self.r) if self.p + self.r > 0 else 0.0

    @property
    def loss_rate(self) -> float:
        """Long-run fraction of messages lost."""
        pi_bad = self.bad_fraction
        return pi_bad * self.loss_bad + (1.0 - pi_bad) * self.loss_good
