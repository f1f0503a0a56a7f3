"""The study's statistics (synform/study/stats.py) against scipy's."""

from __future__ import annotations

import random

import pytest
from scipy import special, stats

from synform.study.stats import betainc, mean_ci, paired, summary, t_quantile, wilcoxon_p


@pytest.mark.parametrize("df", [1, 2, 3, 5, 9, 19, 49, 200])
@pytest.mark.parametrize("p", [0.5, 0.9, 0.975, 0.995, 0.025])
def test_t_quantile_matches_scipy(df: int, p: float) -> None:
    assert t_quantile(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("a,b", [(0.5, 0.5), (1.0, 0.5), (10.0, 0.5), (3.0, 7.0)])
@pytest.mark.parametrize("x", [0.01, 0.3, 0.5, 0.9, 0.999])
def test_betainc_matches_scipy(a: float, b: float, x: float) -> None:
    assert betainc(a, b, x) == pytest.approx(special.betainc(a, b, x), rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("n", [1, 4, 8, 20, 35, 50, 51, 80])
@pytest.mark.parametrize("shift", [0.0, 0.4])
def test_wilcoxon_matches_scipy_without_ties(n: int, shift: float) -> None:
    rng = random.Random(n * 7 + int(shift * 10))
    d = [rng.gauss(shift, 1.0) for _ in range(n)]
    method = "exact" if n <= 50 else "approx"
    assert wilcoxon_p(d) == pytest.approx(stats.wilcoxon(d, method=method).pvalue, rel=1e-9)


def test_wilcoxon_with_ties_and_zeros_is_scipys_normal_approximation() -> None:
    d = [1.0, 1.0, 2.0, -1.0, 3.0, 3.0, -2.0, 4.0, 0.0, 5.0, 0.0, -0.5]
    want = stats.wilcoxon(d, method="approx", zero_method="wilcox").pvalue
    assert wilcoxon_p(d) == pytest.approx(want, rel=1e-9)


def test_no_difference_has_no_p_value() -> None:
    assert wilcoxon_p([0.0, 0.0, 0.0]) is None
    d = paired([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert (d["mean"], d["ci95"], d["wilcoxon_p"]) == (0.0, [0.0, 0.0], None)


def test_summary_by_hand() -> None:
    s = summary([3.0, 1.0, 2.0, 6.0])
    assert (s["n"], s["mean"], s["median"], s["min"], s["max"]) == (4, 3.0, 2.5, 1.0, 6.0)
    half = stats.t.ppf(0.975, 3) * stats.tstd([3.0, 1.0, 2.0, 6.0]) / 2
    assert s["ci95"] == pytest.approx([3.0 - half, 3.0 + half], rel=1e-12)
    assert summary([])["mean"] is None and mean_ci([1.0]) is None
