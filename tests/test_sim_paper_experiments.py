"""The paper's §4 experiments, reproduced in the sim shell (claims as test names)."""

from __future__ import annotations

import pytest

from synform.assembly.links import build_links
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import simulate

A_MAX, V_MAX, TOL = 5.0, 2.0, 1e-6


def run(name: str, overrides: list[str] | None = None, seed: int | None = None) -> dict:
    return simulate(load_scenario(resolve_scenario(name), overrides), seed=seed).metrics


@pytest.fixture(scope="module")
def line() -> dict:
    return run("paper_4_1_line")


@pytest.fixture(scope="module")
def circle() -> dict:
    return run("paper_4_1_circle")


@pytest.mark.parametrize("scenario", ["line", "circle"])
def test_4_1_mpc_follower_stays_within_velocity_and_acceleration_bounds(scenario, request):
    f1 = request.getfixturevalue(scenario)["robots"]["f1"]
    assert f1["max_abs_dv_dt"] <= A_MAX + TOL and f1["max_abs_dw_dt"] <= A_MAX + TOL
    assert f1["max_abs_v"] <= V_MAX + TOL and f1["max_abs_w"] <= V_MAX + TOL


@pytest.mark.parametrize("scenario", ["line", "circle"])
def test_4_1_io_linearization_follower_jumps(scenario, request):
    f2 = request.getfixturevalue(scenario)["robots"]["f2"]
    assert f2["max_abs_dv_dt"] > A_MAX and f2["max_abs_dw_dt"] > A_MAX


def test_4_1_both_followers_settle_on_the_line(line):
    for f in ("f1", "f2"):
        assert line["robots"][f]["settle_time_s"] is not None
        assert line["robots"][f]["steady_rms_m"] < 0.01


def test_4_1_circle_offset_is_a_short_horizon_effect_that_falls_with_n(circle):
    """On a curve the paper's error has no equilibrium at 0, so f1 keeps an offset; at the
    paper's N = 10 it is mostly the short horizon's (docs/control.md): twice the horizon
    leaves well under half of it, and neither run converges by falling back."""
    f1 = circle["robots"]["f1"]
    assert f1["settle_time_s"] is not None
    assert f1["counters"]["solver_unconverged"] == 0
    longer = run("paper_4_1_circle", ["controller.horizon=20", "controller.codegen=false"])
    f1_20 = longer["robots"]["f1"]
    assert f1_20["settle_time_s"] is not None
    assert 0.0 < f1_20["steady_rms_m"] < 0.5 * f1["steady_rms_m"]


def test_4_2_alg2_converges_under_delay_while_the_naive_follower_does_not():
    m = run("paper_4_2")
    f1, f2 = m["robots"]["f1"], m["robots"]["f2"]
    assert f1["settle_time_s"] is not None
    assert f2["settle_time_s"] is None
    assert f1["steady_rms_m"] * 5 <= f2["steady_rms_m"]


def test_4_3_alg3_finds_syn_points_and_every_follower_settles():
    # Seed 1, 60 s. Syn points are random (mean δ·K² = 12.1 s apart, K = 11): over seeds
    # 1-30, 29 settle within 60 s (median 31.0 s, max 48.6 s); seed 17 does not, because
    # f1 sees no syn point in 60 s (measured with `synform sim paper_4_3 --seed N`).
    m = run("paper_4_3", seed=1)
    for rid in ("f1", "f2", "f3", "f4"):
        r = m["robots"][rid]
        assert r["syn_points"] > 0, rid
        assert r["settle_time_s"] is not None, rid
    assert m["all_settled"]


def test_4_3_alg2_trusting_skewed_clocks_fails_to_settle():
    modes = [f"robots.{f}.delay_mode=buffer" for f in ("f1", "f2", "f3", "f4")]
    m = run("paper_4_3", modes, seed=1)
    assert not m["all_settled"]
    assert all(m["robots"][f]["settle_time_s"] is None for f in ("f1", "f2", "f3", "f4"))


def _without_timing(m: dict) -> dict:
    for r in m["robots"].values():
        for k in ("solve_ms_p50", "solve_ms_p99", "deadline_misses"):
            r.pop(k)
    return m


def test_same_seed_same_metrics_different_seed_different_delays():
    scn = load_scenario(resolve_scenario("paper_4_3"), ["duration_s=15"])
    a, b, c = (simulate(scn, seed=s) for s in (4, 4, 5))
    assert _without_timing(a.metrics) == _without_timing(b.metrics)
    assert [t.seq_used for t in a.ticks["f1"]] == [t.seq_used for t in b.ticks["f1"]]
    assert a.counters == b.counters
    links_a, links_c = build_links(scn, 4), build_links(scn, 5)
    draws = [
        [links[k].transmit(0.0, b"")[0][0] for _ in range(50)]
        for links in (links_a, links_c)
        for k in [("leader", "f1")]
    ]
    assert draws[0] != draws[1]
    assert _without_timing(a.metrics) != _without_timing(c.metrics)
