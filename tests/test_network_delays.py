"""Delivered delays follow the configured distribution (seeded KS / chi-square tests)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from link_helpers import delays_s, link, send
from scipy import stats

N = 20_000
ALPHA = 1e-3  # a correct model fails a seeded test this rarely; a wrong one always does


def delivered(delay: dict, n: int = N, **network) -> np.ndarray:
    net = {"dmin_s": 0.0, "dmax_s": 2.0, "delay": delay, **network}
    return np.array(delays_s(send(link(net, seed=3), n)))


def test_uniform_is_uniform_and_not_normal():
    d = delivered({"dist": "uniform", "min_s": 0.2, "max_s": 0.9})
    assert stats.kstest(d, stats.uniform(loc=0.2, scale=0.7).cdf).pvalue > ALPHA
    assert stats.kstest(d, stats.norm(loc=0.55, scale=0.2).cdf).pvalue < ALPHA
    assert d.min() >= 0.2 and d.max() <= 0.9


def test_uniform_steps_hits_every_whole_period_equally():
    d = delivered({"dist": "uniform_steps", "min_steps": 2, "max_steps": 7})
    steps = d / 0.1
    assert np.allclose(steps, np.round(steps))
    counts = np.bincount(np.round(steps).astype(int), minlength=8)[2:]
    assert counts.min() > 0 and np.count_nonzero(counts) == 6
    assert stats.chisquare(counts).pvalue > ALPHA


@pytest.mark.parametrize(
    ("mean_s", "std_s", "min_s", "max_s"),
    [(0.5, 0.4, 0.0, 1.0), (0.1, 0.3, 0.0, 1.5), (1.8, 0.5, 0.2, 2.0)],
)
def test_truncated_normal(mean_s, std_s, min_s, max_s):
    cfg = {"dist": "normal", "mean_s": mean_s, "std_s": std_s, "min_s": min_s, "max_s": max_s}
    d = delivered(cfg)
    a, b = (min_s - mean_s) / std_s, (max_s - mean_s) / std_s
    ref = stats.truncnorm(a, b, loc=mean_s, scale=std_s)
    assert stats.kstest(d, ref.cdf).pvalue > ALPHA
    assert d.min() >= min_s and d.max() <= max_s
    # The untruncated normal is a different distribution: the test can tell.
    assert stats.kstest(d, stats.norm(mean_s, std_s).cdf).pvalue < ALPHA


def test_normal_without_max_is_unbounded_above():
    d = delivered({"dist": "normal", "mean_s": 0.3, "std_s": 0.2}, exceed_bound=True, dmax_s=0.5)
    ref = stats.truncnorm((0.0 - 0.3) / 0.2, np.inf, loc=0.3, scale=0.2)
    assert stats.kstest(d, ref.cdf).pvalue > ALPHA
    assert d.max() > 0.5  # beyond the declared bound, as the scenario said it may be


def test_shifted_pareto_long_tail():
    cfg = {"dist": "pareto", "min_s": 0.05, "scale_s": 0.1, "alpha": 2.5}
    d = delivered(cfg, exceed_bound=True)
    ref = stats.lomax(c=2.5, loc=0.05, scale=0.1)
    assert stats.kstest(d, ref.cdf).pvalue > ALPHA
    assert d.min() >= 0.05
    assert np.mean(d) == pytest.approx(0.05 + 0.1 / 1.5, rel=0.05)


def test_shifted_pareto_truncated_at_max():
    d = delivered({"dist": "pareto", "min_s": 0.05, "scale_s": 0.1, "alpha": 1.2, "max_s": 0.6})
    ref = stats.lomax(c=1.2, loc=0.05, scale=0.1)
    assert stats.kstest(d, lambda x: ref.cdf(x) / ref.cdf(0.6)).pvalue > ALPHA
    assert d.max() <= 0.6


def test_empirical_table_is_its_interpolated_quantile_function():
    table = np.random.default_rng(9).gamma(2.0, 0.1, size=200)
    d = delivered({"dist": "empirical", "samples_s": table.tolist()})
    xs = np.sort(table)
    cdf = lambda x: np.interp(x, xs, np.linspace(0.0, 1.0, xs.size))  # noqa: E731
    assert stats.kstest(d, cdf).pvalue > ALPHA
    assert d.min() >= xs[0] and d.max() <= xs[-1]


def test_constant_delay():
    assert delivered({"dist": "constant", "delay_s": 0.25}, n=100) == pytest.approx([0.25] * 100)


def test_fifo_never_reorders_and_random_delays_do():
    net = {"dmax_s": 1.0, "delay": {"dist": "uniform", "min_s": 0.0, "max_s": 1.0}}
    plain = [c[0][0] for _, c in send(link(net), 2000)]
    fifo = send(link({**net, "fifo": True}), 2000)
    times = [c[0][0] for _, c in fifo]
    assert any(b < a for a, b in itertools.pairwise(plain))
    assert all(b >= a for a, b in itertools.pairwise(times))
    # Holding a message for its predecessor never pushes it past the distribution's max.
    assert min(delays_s(fifo)) >= 0.0 and max(delays_s(fifo)) <= 1.0 + 1e-12


def test_delay_draws_do_not_depend_on_other_faults():
    """The delay of message k is the same with and without loss (common random numbers)."""
    net = {"dmax_s": 1.0, "delay": {"dist": "uniform", "min_s": 0.0, "max_s": 1.0}}
    clean = send(link(net), 500)
    lossy = send(link({**net, "loss": {"model": "bernoulli", "p": 0.4}, "corrupt": 0.2}), 500)
    kept = [(a, b) for (_, a), (_, b) in zip(clean, lossy, strict=True) if b]
    assert 200 < len(kept) < 400
    assert all(a[0][0] == b[0][0] for a, b in kept)
