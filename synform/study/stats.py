"""Statistics over seeds: summaries with a 95 % confidence interval of the mean, and the
paired comparison of a variant with the baseline on the same seeds.

Pure Python (no scipy at run time): Student's t quantile by bisection on its CDF (the
regularized incomplete beta function by its continued fraction), and the Wilcoxon
signed-rank test, exact for small samples without ties, else the normal approximation
with the tie correction; ``tests/test_study_stats.py`` holds both to scipy.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import Any

CONFIDENCE = 0.95
EXACT_MAX_N = 50  # exact signed-rank distribution up to this many non-zero differences


def summary(values: Sequence[float]) -> dict[str, Any]:
    """n, mean, median, the 95 % t-interval of the mean, min and max (None when empty)."""
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "median": None, "ci95": None, "min": None, "max": None}
    mean = math.fsum(values) / n
    return {
        "n": n,
        "mean": mean,
        "median": statistics.median(values),
        "ci95": mean_ci(values),
        "min": min(values),
        "max": max(values),
    }


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> list[float] | None:
    """Student's t-interval of the mean; None for fewer than two values."""
    n = len(values)
    if n < 2:
        return None
    mean = math.fsum(values) / n
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = t_quantile(0.5 + confidence / 2, n - 1) * sd / math.sqrt(n)
    return [mean - half, mean + half]


def paired(variant: Sequence[float], baseline: Sequence[float]) -> dict[str, Any]:
    """Differences variant − baseline over the same seeds: their summary and the
    two-sided Wilcoxon signed-rank p-value (None when every difference is zero)."""
    diffs = [v - b for v, b in zip(variant, baseline, strict=True)]
    out = summary(diffs)
    out["wilcoxon_p"] = wilcoxon_p(diffs)
    return out


# -- Student's t -----------------------------------------------------------------------------


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        for num in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    ln = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    front = math.exp(ln + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: int) -> float:
    t2 = t * t
    if t2 < df:  # near 0, from 1 - x = t²/(df + t²): x itself would round to 1
        tail = 0.5 * (1.0 - betainc(0.5, df / 2.0, t2 / (df + t2)))
    else:
        tail = 0.5 * betainc(df / 2.0, 0.5, df / (df + t2))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom (bisection)."""
    lo, hi = -1e3, 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return 0.5 * (lo + hi)


# -- Wilcoxon signed-rank ------------------------------------------------------------------


def _ranks(values: Sequence[float]) -> list[float]:
    """Average ranks (1-based) of ``values``."""
    order = sorted(range(len(values)), key=values.__getitem__)
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def wilcoxon_p(diffs: Sequence[float]) -> float | None:
    """Two-sided p-value of the signed-rank test; zero differences are dropped (Wilcoxon's
    rule). Exact without ties for up to :data:`EXACT_MAX_N` differences, else the normal
    approximation with the tie correction (no continuity correction)."""
    d = [x for x in diffs if x != 0.0]
    n = len(d)
    if n == 0:
        return None
    absd = [abs(x) for x in d]
    ranks = _ranks(absd)
    w_plus = math.fsum(r for r, x in zip(ranks, d, strict=True) if x > 0)
    ties = len(set(absd)) < n
    if n <= EXACT_MAX_N and not ties:
        counts = [1]  # counts[s]: subsets of 1..n whose ranks sum to s
        for k in range(1, n + 1):
            nxt = counts + [0] * k
            for s, c in enumerate(counts):
                nxt[s + k] += c
            counts = nxt
        total = 2**n
        w = round(w_plus)
        lower = sum(counts[: w + 1]) / total
        upper = sum(counts[w:]) / total
        return min(1.0, 2.0 * min(lower, upper))
    mean = n * (n + 1) / 4
    var = n * (n + 1) * (2 * n + 1) / 24
    groups: dict[float, int] = {}
    for a in absd:
        groups[a] = groups.get(a, 0) + 1
    var -= sum(t**3 - t for t in groups.values()) / 48
    if var <= 0:
        return None
    z = (w_plus - mean) / math.sqrt(var)
    return math.erfc(abs(z) / math.sqrt(2.0))
