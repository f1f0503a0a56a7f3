"""``synform sim`` with link faults from the scenario: it runs, and the counters show them."""

from __future__ import annotations

import json

from click.testing import CliRunner

from synform.cli.main import cli
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim.simulator import simulate

PARTITION = 'network.faults=[{match="leader->*",at_s=4.0,for_s=2.0,partition=true}]'


def test_sim_with_a_lossy_link_runs_and_counts_the_losses(tmp_path):
    out = tmp_path / "m.json"
    res = CliRunner().invoke(
        cli,
        [
            "sim",
            "paper_4_3",
            "--quiet",
            "--duration",
            "10",
            "--set",
            'network.links=[{match="leader->f1",loss={model="bernoulli",p=0.3}}]',
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "links" in res.output and "drop loss" in res.output
    m = json.loads(out.read_text())
    lossy, clean = m["links"]["leader->f1"], m["links"]["leader->f2"]
    assert lossy["sent"] == clean["sent"] == 101
    assert 15 < lossy["dropped_loss"] < 50 and clean["dropped"] == 0
    assert lossy["delivered"] == lossy["sent"] - lossy["dropped_loss"]
    # The follower saw exactly what the link delivered before the run ended (or less).
    assert m["robots"]["f1"]["counters"]["received"] <= lossy["delivered"]
    assert m["robots"]["f2"]["counters"]["received"] > m["robots"]["f1"]["counters"]["received"]


def test_a_scheduled_partition_drops_exactly_the_leaders_messages_in_its_window():
    scn = load_scenario(resolve_scenario("paper_4_3"), [PARTITION])
    res = simulate(scn, duration_s=8.0)
    # paper_4_3's leader clock is ideal: it sends at k·0.1 s, 20 of them in [4, 6).
    for name in ("leader->f1", "leader->f2"):
        assert res.links[name]["dropped_partition"] == 20
    assert res.links["f1->f3"]["dropped"] == 0
    starts = [e for e in res.events if e["event"].startswith("fault_")]
    assert [(e["t_s"], e["event"], e["set"]) for e in starts] == [
        (4.0, "fault_start", "partition=on"),
        (6.0, "fault_end", "partition=on"),
    ]
    assert res.metrics["links"] == res.links


def test_sim_without_faults_reports_clean_links():
    res = simulate(load_scenario(resolve_scenario("paper_4_3")), duration_s=3.0)
    for st in res.links.values():
        assert st["dropped"] == st["duplicated"] == st["corrupted"] == st["beyond_dmax"] == 0
        assert st["delivered"] == st["sent"] > 0
        assert st["delay_s"]["min"] >= 0.0 and st["delay_s"]["max"] <= 1.0 + 1e-9
