"""Per-message delay distributions, seeded and pure (``docs/network.md``, "Delay").

Each model draws one delay in seconds from a generator it is handed; the bounds a
model can reach are stated once, by the scenario's ``delay_bounds_s``. All but
``uniform_steps`` are continuous; truncated ones sample by inverse CDF, so every draw
costs exactly one random number and the bounds hold exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Protocol

import numpy as np


class DelayDist(Protocol):
    """A delay distribution in seconds."""

    def sample(self, rng: np.random.Generator) -> float: ...


@dataclass(frozen=True)
class ConstantDelay:
    delay_s: float

    def sample(self, rng: np.random.Generator) -> float:
        return self.delay_s


@dataclass(frozen=True)
class UniformDelay:
    """Continuous uniform in ``[min_s, max_s]``."""

    min_s: float
    max_s: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.min_s, self.max_s))


@dataclass(frozen=True)
class UniformStepsDelay:
    """Uniform over whole sampling periods: ``k·period_s`` with k in [Dmin, Dmax] (paper §4)."""

    min_steps: int
    max_steps: int
    period_s: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.integers(self.min_steps, self.max_steps + 1)) * self.period_s


@dataclass(frozen=True)
class TruncatedNormalDelay:
    """Normal(mean_s, std_s) restricted to ``[min_s, max_s]`` (``max_s`` may be inf)."""

    mean_s: float
    std_s: float
    min_s: float
    max_s: float
    _nd: NormalDist = field(init=False, repr=False, compare=False)
    _u_lo: float = field(init=False, repr=False, compare=False)
    _u_hi: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nd = NormalDist(self.mean_s, self.std_s)
        object.__setattr__(self, "_nd", nd)
        object.__setattr__(self, "_u_lo", nd.cdf(self.min_s))
        object.__setattr__(self, "_u_hi", nd.cdf(self.max_s) if math.isfinite(self.max_s) else 1.0)

    def sample(self, rng: np.random.Generator) -> float:
        u = float(rng.uniform(self._u_lo, self._u_hi))
        u = min(max(u, 1e-16), 1.0 - 1e-16)  # inv_cdf needs 0 < u < 1
        return min(max(self._nd.inv_cdf(u), self.min_s), self.max_s)


@dataclass(frozen=True)
class ShiftedParetoDelay:
    """Long-tailed: ``min_s`` + Lomax(alpha, scale_s), optionally truncated at ``max_s``.

    CDF ``F(x) = 1 - (1 + (x - min_s)/scale_s)^-alpha`` for ``x >= min_s``; the mean is
    ``min_s + scale_s/(alpha - 1)`` for ``alpha > 1`` (infinite otherwise).
    """

    min_s: float
    scale_s: float
    alpha: float
    max_s: float

    def cdf(self, x_s: float) -> float:
        if x_s <= self.min_s:
            return 0.0
        return 1.0 - (1.0 + (x_s - self.min_s) / self.scale_s) ** -self.alpha

    def sample(self, rng: np.random.Generator) -> float:
        u_hi = self.cdf(self.max_s) if math.isfinite(self.max_s) else 1.0
        u = float(rng.uniform(0.0, u_hi))
        x = self.min_s + self.scale_s * ((1.0 - u) ** (-1.0 / self.alpha) - 1.0)
        return min(x, self.max_s)


@dataclass(frozen=True)
class EmpiricalDelay:
    """A measured table: the linearly interpolated quantile function of its samples.

    A draw picks ``u`` uniform in [0, 1] and returns the sample quantile at ``u``, so
    delays are continuous between the smallest and the largest entry.
    """

    sorted_s: tuple[float, ...]

    def sample(self, rng: np.random.Generator) -> float:
        s = self.sorted_s
        pos = float(rng.uniform(0.0, 1.0)) * (len(s) - 1)
        if len(s) == 1:
            return s[0]
        i = min(int(pos), len(s) - 2)
        return s[i] + (pos - i) * (s[i + 1] - s[i])
