"""Paper §4.3 with every follower on the envelope: the formation settles long before the
paper's 30.3 s and before Alg. 3 does on the same seed."""

from __future__ import annotations

import pytest

from synform.scenario.loading import load_scenario
from synform.sim import sync_study as ss
from synform.sim.simulator import simulate

PAPER_FORMATION_S = 30.3


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_paper_4_3_envelope_settles_well_before_the_paper(configs, seed) -> None:
    scn = load_scenario(configs / "paper_4_3_envelope.toml")
    env = simulate(scn, seed=seed, duration_s=40.0).metrics
    assert env["all_settled"]
    assert env["formation_settle_time_s"] < PAPER_FORMATION_S / 2
    for rid, m in env["robots"].items():
        if m["leader"] is None:
            continue
        assert m["delay_mode"] == "envelope"
        # Aligned once a delay-D message came (1 in K): p99 ≈ 5 s, Alg. 3's mean is 12.1 s.
        assert m["sync_time_s"] is not None and m["sync_time_s"] < 8.0, rid
        assert m["phase_error_ms_p50_after_10s"] < 5.0, rid  # whole-period delays: exact
        assert m["counters"].get("realign", 0) == 0, rid
        assert m["counters"].get("stale", 0) == 0, rid  # never brakes for want of data


def test_the_envelope_settles_before_alg3_on_the_paper_scenario(configs) -> None:
    env = simulate(load_scenario(configs / "paper_4_3_envelope.toml"), duration_s=40.0).metrics
    alg3 = simulate(load_scenario(configs / "paper_4_3.toml"), duration_s=40.0).metrics
    assert alg3["formation_settle_time_s"] is None or (
        env["formation_settle_time_s"] < alg3["formation_settle_time_s"]
    )


@pytest.mark.parametrize(("declared_ppm", "expect_violations"), [(200.0, False), (0.0, True)])
def test_the_sim_checks_every_claim_against_the_truth(declared_ppm, expect_violations) -> None:
    """Clocks 200 ppm apart: declared, every instant's claim holds; declared away (0 ppm),
    the claims go wrong and the sim's ground-truth check counts them."""
    raw = ss.base_scenario(["duration_s=60", f"sync.max_drift_ppm={declared_ppm}"])
    trial = ss.draw_trial(0, 1)  # leader at −100 ppm, follower at +100 ppm
    scn = ss.trial_scenario(raw, ss.VARIANTS["drift"], trial, "envelope")
    m = simulate(scn).metrics["robots"]["follower"]
    assert (m["envelope_bound_violations"] > 0) is expect_violations
    assert m["envelope_bound_violations"] == int(ss.run_trial(scn).outside.sum())
