"""The slot reference in closed loop (sim shell, seeded): zero steady error on curves, and
riding through bursts of lost messages. Small versions of the default scenario."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.scenario.overrides import apply_overrides
from synform.scenario.schema import Scenario
from synform.sim.simulator import simulate

GE_LOSS = 'network.loss={model="gilbert_elliott",p=0.05,r=0.1}'  # ≈33 % loss, 1 s bursts


def small_default(robots: tuple[str, ...], duration_s: float, overrides: list[str]) -> Scenario:
    """The bundled default scenario cut to ``robots``, every follower on the envelope."""
    path = resolve_scenario("default")
    raw = tomllib.loads(path.read_text())
    raw["robots"] = {k: v for k, v in raw["robots"].items() if k in robots}
    for rid in robots:
        if raw["robots"][rid].get("leader"):
            raw["robots"][rid]["delay_mode"] = "envelope"
    raw["duration_s"] = duration_s
    return scenario_from_dict(apply_overrides(raw, overrides), path.parent)


def followers(m: dict) -> dict[str, dict]:
    return {rid: r for rid, r in m["robots"].items() if r["leader"] is not None}


@pytest.mark.parametrize("v, w", [(1.0, 0.25), (0.8, -0.3)])
def test_every_follower_holds_its_slot_on_a_curve(v: float, w: float) -> None:
    ref = [f"robots.leader.reference.v_mps={v}", f"robots.leader.reference.w_radps={w}"]
    m = simulate(small_default(("leader", "f1", "f2"), 30.0, ref), seed=7).metrics
    for rid, r in followers(m).items():
        assert r["steady_rms_m"] <= 0.02, rid
    # The paper's reference on the same path cannot meet that bound: e = 0 is not its
    # equilibrium, so every follower keeps an offset (whose size depends on the horizon).
    paper = simulate(
        small_default(("leader", "f1", "f2"), 30.0, [*ref, 'controller.reference="paper"']), seed=7
    ).metrics
    assert all(r["steady_rms_m"] > 0.02 for r in followers(paper).values())


def test_paper_4_1_circle_with_the_slot_reference_holds_f1_within_a_centimetre() -> None:
    scn = load_scenario(resolve_scenario("paper_4_1_circle"), ['controller.reference="slot"'])
    assert simulate(scn).metrics["robots"]["f1"]["steady_rms_m"] <= 0.01


def test_a_chain_rides_through_loss_bursts_and_never_leaves_its_slot_once_settled() -> None:
    # Seed 2: on leader->f1 and f1->f3 the longest bursts outlast the old 1.5 s reach.
    scn = small_default(("leader", "f1", "f3"), 40.0, [GE_LOSS])
    m = simulate(scn, seed=2).metrics
    assert m["all_settled"]
    for rid, r in followers(m).items():
        assert r["max_error_after_settle_m"] <= 0.3, rid
    # With the paper's short reach and its brake the same bursts throw the chain apart.
    old = ["controller.extrapolation_steps=5", 'controller.stop="brake"', GE_LOSS]
    m = simulate(small_default(("leader", "f1", "f3"), 40.0, old), seed=2).metrics
    assert not m["all_settled"]


def test_past_the_budget_a_follower_glides_with_its_leader_and_returns_without_overshoot() -> None:
    # A 6 s blackout of leader->f1 from t = 20 s: past the 5 s reach f1 stops with its
    # estimated leader; when messages return it closes the gap without passing its slot.
    cut = 'network.faults=[{match="leader->f1",at_s=20.0,for_s=6.0,partition=true}]'
    res = simulate(small_default(("leader", "f1"), 45.0, [cut]), seed=7)
    f1 = res.metrics["robots"]["f1"]
    assert f1["counters"]["stopping"] > 0
    assert all(k.action == "control" for k in res.ticks["f1"] if k.t_true_s >= 20.0)
    t = np.asarray(res.samples.t_s)
    along = _along_track_error(res, "leader", "f1", 2.0, math.radians(30))
    back = t >= 27.0  # the first message after the blackout has arrived (delay ≤ 1 s)
    assert along[back][0] < -0.5  # behind its slot when messages return
    assert np.max(along[back]) <= 0.01  # never ahead of it afterwards
    assert abs(along[-1]) <= 0.01


def _along_track_error(res, leader: str, rid: str, rho: float, phi: float) -> np.ndarray:
    """Signed distance of ``rid`` ahead of its eq. 5 slot along the leader's heading."""
    lead = np.asarray(res.samples.poses[leader])
    pos = np.asarray(res.samples.poses[rid])
    slot = lead[:, :2] - rho * np.stack([np.cos(phi + lead[:, 2]), np.sin(phi + lead[:, 2])], 1)
    d = pos[:, :2] - slot
    return d[:, 0] * np.cos(lead[:, 2]) + d[:, 1] * np.sin(lead[:, 2])


def test_bernoulli_loss_keeps_working() -> None:
    lossy = ['network.loss={model="bernoulli",p=0.3}']
    m = simulate(small_default(("leader", "f1", "f3"), 30.0, lossy), seed=7).metrics
    assert m["all_settled"] and m["formation_settle_time_s"] < 20.0
