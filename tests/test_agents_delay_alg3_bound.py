"""The syn-point waiting bound used by the real-time tests, checked against brute force."""

from __future__ import annotations

import itertools

import pytest
from syn_bounds import independent_estimate, instants_for, p_no_syn_point


def _brute_force(n: int, dmin: int, dmax: int) -> float:
    """P(no syn point in instants dmax .. dmax+n-1), over every delay sequence."""
    k = dmax - dmin + 1
    seqs = range(n + dmax - dmin)  # every message that can arrive in those instants
    none = 0
    for delays in itertools.product(range(dmin, dmax + 1), repeat=len(seqs)):
        arrive: dict[int, list[int]] = {}
        for s, d in zip(seqs, delays, strict=True):
            arrive.setdefault(s + d, []).append(s)
        syn = any(
            (got := arrive.get(t)) and max(got) - min(got) == dmax - dmin
            for t in range(dmax, dmax + n)
        )
        none += not syn
    return none / k ** len(seqs)


@pytest.mark.parametrize(("dmin", "dmax", "n"), [(0, 1, 6), (0, 2, 5), (1, 3, 6), (0, 3, 4)])
def test_the_exact_probability_matches_brute_force(dmin: int, dmax: int, n: int) -> None:
    for m in range(n + 1):
        assert p_no_syn_point(m, dmax - dmin + 1) == pytest.approx(_brute_force(m, dmin, dmax))


def test_the_bound_is_the_fewest_instants_and_close_to_the_independent_estimate() -> None:
    for k in (2, 3, 6, 11):
        n = instants_for(1e-4, k)
        assert p_no_syn_point(n, k) <= 1e-4 < p_no_syn_point(n - 1, k)
        assert n <= independent_estimate(1e-4, k)  # mutually exclusive events: sooner
    assert instants_for(1e-4, 1) == 1
