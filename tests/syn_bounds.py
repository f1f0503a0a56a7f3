"""How long Alg. 3 may wait for a syn point, as a bound that fails with a stated probability.

Model: the sender sends one message per period, each delayed by an independent whole
number of periods drawn uniformly from ``[D, D̄]`` (the scenarios' ``uniform_steps``),
``K = D̄ − D + 1`` values. Instant ``k`` is a syn point (Alg. 3 line 17: the seqs received
in it span exactly ``D̄ − D``) iff message ``k − D̄`` took ``D̄`` and message ``k − D``
took ``D``: probability ``1/K²`` per instant. Consecutive instants are not independent
(the syn points at ``k`` and ``k + D̄ − D`` share a message), so the exact probability of
no syn point in ``n`` instants is computed here: the seqs split into ``D̄ − D`` chains
(residue classes), independent of each other; along one chain, a syn point is the pattern
"this message took D̄, the next took D", counted with a two-state transfer matrix.
"""

from __future__ import annotations

import math


def p_no_syn_point(n: int, k: int) -> float:
    """Probability that ``n`` consecutive instants hold no syn point (``K = k``)."""
    if k == 1:
        return 0.0 if n > 0 else 1.0  # every instant is a syn point
    chains = k - 1
    p = 1.0
    for c in range(chains):
        pairs = n // chains + (1 if c < n % chains else 0)  # instants on chain c
        # state after each message: (last took D̄, last did not); a pair is one more message
        top, rest = 1.0 / k, (k - 1.0) / k
        for _ in range(pairs):
            # next message: D̄ (1/K) -> top; D (1/K) after a top = syn point (lost);
            # anything else -> rest
            top, rest = (top + rest) / k, top * (k - 2.0) / k + rest * (k - 1.0) / k
        p *= top + rest
    return p


def instants_for(p_fail: float, k: int) -> int:
    """The fewest consecutive instants that hold a syn point with probability ≥ 1 − p_fail."""
    lo, hi = 0, 1
    while p_no_syn_point(hi, k) > p_fail:
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if p_no_syn_point(mid, k) <= p_fail else (mid, hi)
    return hi


def independent_estimate(p_fail: float, k: int) -> int:
    """``n`` from ``(1 − 1/K²)^n ≤ p_fail``, as if instants were independent (a cross-check)."""
    return math.ceil(math.log(p_fail) / math.log(1.0 - 1.0 / k**2))
