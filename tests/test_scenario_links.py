"""The scenario's network section: layering, the delay-bound rule, delay tables, and
one-line errors naming the field (exit code 2 from the CLI)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from link_helpers import scenario
from scenario_text import star_robots

from synform.cli.main import cli
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import bundled_scenarios, load_scenario, scenario_from_dict
from synform.scenario.schema import Scenario

UNIFORM = {"dist": "uniform", "min_s": 0.0, "max_s": 1.0}


def error(network: dict) -> str:
    with pytest.raises(ScenarioError) as exc:
        scenario({"dmax_s": 1.0, "delay": UNIFORM, **network})
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize(
    ("network", "start"),
    [
        ({"loss": {"model": "bernoulli", "p": 1.5}}, "network.loss.p:"),
        ({"loss": {"model": "gilbert_elliott", "p": 0.1, "r": -0.1}}, "network.loss.r:"),
        ({"loss": {"model": "burst", "p": 0.1}}, "network.loss:"),
        ({"duplicate": 2.0}, "network.duplicate:"),
        ({"corrupt": float("nan")}, "network.corrupt:"),
        ({"delay": {"dist": "uniform", "min_s": 0.6, "max_s": 0.2}}, "network.delay: min_s"),
        ({"delay": {"dist": "gamma", "k": 2}}, "network.delay: Input tag 'gamma'"),
        (
            {"delay": {"dist": "normal", "mean_s": 0.5, "std_s": 0.0, "max_s": 1}},
            "network.delay.std_s",
        ),
        (
            {"delay": {"dist": "normal", "mean_s": 9.0, "std_s": 0.1, "max_s": 1}},
            "network.delay: [min_s",
        ),
        (
            {"delay": {"dist": "pareto", "min_s": 0.5, "scale_s": 0.1, "alpha": 2, "max_s": 0.5}},
            "network.delay: min_s",
        ),
        (
            {"delay": {"dist": "uniform", "min_s": 0.0, "max_s": float("inf")}},
            "network.delay.max_s",
        ),
        (
            {"violation": {"p": 0.1, "extra": {"dist": "constant", "delay_s": 0.0}}},
            "network.violation.extra:",
        ),
        ({"rate": {"msgs_per_s": 0.0}}, "network.rate.msgs_per_s:"),
        (
            {"links": [{"match": "leader->f9", "duplicate": 0.1}]},
            "network.links.0.match: 'leader->f9' matches no link",
        ),
        ({"links": [{"match": "leader=>f1", "duplicate": 0.1}]}, "network.links.0.match:"),
        ({"links": [{"match": "leader->f1"}]}, "network.links.0: 'leader->f1' sets nothing"),
        ({"links": [{"match": "*", "delay": None}]}, "network.links.0.delay"),
        (
            {"faults": [{"match": "*->f3", "at_s": 1.0, "partition": True}]},
            "network.faults.0.match: '*->f3' matches no link",
        ),
        ({"faults": [{"match": "*", "at_s": -1.0, "partition": True}]}, "network.faults.0.at_s:"),
        (
            {"faults": [{"match": "*", "at_s": 1.0, "for_s": 0.0, "partition": True}]},
            "network.faults.0.for_s:",
        ),
        ({"faults": [{"match": "*", "at_s": 1.0, "lose": 0.5}]}, "network.faults.0.lose:"),
    ],
)
def test_bad_network_names_the_field(network, start):
    assert error(network).startswith(start)


@pytest.mark.parametrize(
    ("network", "where"),
    [
        ({"delay": {"dist": "normal", "mean_s": 0.5, "std_s": 0.2}}, "network.delay"),
        ({"delay": {"dist": "pareto", "min_s": 0.0, "scale_s": 0.1, "alpha": 2}}, "network.delay"),
        (
            {"links": [{"match": "*->f2", "delay": {"dist": "constant", "delay_s": 1.5}}]},
            "network.links.0.delay",
        ),
        ({"dmin_s": 0.2}, "network.delay"),
        ({"rate": {"msgs_per_s": 10.0, "queue": 5}}, "network.rate"),
        (
            {
                "faults": [
                    {
                        "match": "leader->f1",
                        "at_s": 5.0,
                        "for_s": 2.0,
                        "delay": {"dist": "uniform_steps", "min_steps": 0, "max_steps": 12},
                    }
                ]
            },
            "network.faults.0.delay",
        ),
    ],
)
def test_delays_outside_the_declared_bound_must_be_explicit(network, where):
    msg = error(network)
    assert msg.startswith(f"{where}: link leader->f") and "exceed_bound = true" in msg
    scenario({"dmax_s": 1.0, "delay": UNIFORM, **network, "exceed_bound": True})  # said so: ok


def test_bounded_distributions_within_the_bound_are_accepted():
    for delay in (
        {"dist": "normal", "mean_s": 0.5, "std_s": 0.3, "max_s": 1.0},
        {"dist": "pareto", "min_s": 0.05, "scale_s": 0.1, "alpha": 1.5, "max_s": 1.0},
        {"dist": "empirical", "samples_s": [0.1, 0.4, 0.9]},
    ):
        scenario({"dmax_s": 1.0, "delay": delay})
    # Violations are explicit by themselves; a queue that fits the bound is fine.
    extra = {"dist": "uniform", "min_s": 0.1, "max_s": 0.5}
    scenario({"dmax_s": 1.0, "delay": UNIFORM, "violation": {"p": 0.1, "extra": extra}})
    scenario(
        {
            "dmax_s": 1.0,
            "delay": {"dist": "constant", "delay_s": 0.5},
            "rate": {"msgs_per_s": 10.0, "queue": 5},
        }
    )


def test_layers_override_per_field_and_windows_follow_send_time():
    scn = scenario(
        {
            "dmax_s": 1.0,
            "delay": UNIFORM,
            "loss": {"model": "bernoulli", "p": 0.1},
            "links": [
                {"match": "leader->*", "duplicate": 0.2},
                {"match": "*->f2", "loss": {"model": "bernoulli", "p": 0.3}},
            ],
            "faults": [{"match": "*->f1", "at_s": 3.0, "for_s": 2.0, "partition": True}],
        }
    )
    f1, f2 = scn.link_setup("leader", "f1"), scn.link_setup("leader", "f2")
    assert (f1.loss.p, f1.duplicate, f2.loss.p, f2.duplicate) == (0.1, 0.2, 0.3, 0.2)
    assert f2.origin["loss"] == "network.links.1" and f1.origin["loss"] == "network"
    sched = scn.link_schedule("leader", "f1")
    assert [(t, s.partition) for t, s in sched] == [(0.0, False), (3.0, True), (5.0, False)]
    assert sched[1][1].duplicate == 0.2  # a window changes only what it sets
    assert len(scn.link_schedule("leader", "f2")) == 1


def test_existing_scenarios_stay_valid_and_round_trip():
    for path in bundled_scenarios().values():
        scn = load_scenario(path)
        assert Scenario.model_validate(json.loads(scn.model_dump_json())) == scn


def test_unbounded_and_table_delays_round_trip_through_json(tmp_path):
    (tmp_path / "d.csv").write_text("# measured\nseq,delay_s\n1,0.12\n2,0.30\n\n3,0.25\n")
    (tmp_path / "s.toml").write_text(
        """
[network]
dmax_s = 1.0
delay = { dist = "empirical", file = "d.csv" }
[[network.links]]
match = "leader->f1"
delay = { dist = "normal", mean_s = 0.3, std_s = 0.1 }
exceed_bound = true
"""
        + star_robots("f1", phi_deg=30.0)
    )
    scn = load_scenario(tmp_path / "s.toml")
    assert scn.network.delay.samples_s == (0.12, 0.30, 0.25)
    (tmp_path / "d.csv").unlink()  # a served scenario carries its table: no file needed
    again = scenario_from_dict(json.loads(scn.model_dump_json()))
    assert again == scn and again.network.links[0].delay.max_s is None


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (None, "no such file"),
        ("0.1\n-0.2\n", "line 2: '-0.2' is not a delay"),
        ("0.1\nabc\n", "line 2: 'abc' is not a delay"),
        ("0.1\ninf\n", "line 2: 'inf' is not a delay"),
        ("latency_ms\n12\n", "line 1: no delay_s column"),
        ("# nothing\n", "no delays"),
    ],
)
def test_bad_delay_table(tmp_path, text, problem):
    if text is not None:
        (tmp_path / "d.csv").write_text(text)
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(
            {
                "network": {"dmax_s": 1.0, "delay": {"dist": "empirical", "file": "d.csv"}},
                "robots": {
                    "leader": {"reference": {"v_mps": 1.0, "w_radps": 0.0}},
                    "f1": {"leader": "leader", "rho_m": 1.0, "phi_deg": 30.0, "pose": {"x_m": -1}},
                },
            },
            base_dir=tmp_path,
        )
    assert str(exc.value).startswith("network.delay.file: ") and problem in str(exc.value)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ('network.loss={model="bernoulli",p=1.5}', "network.loss.p"),
        ('network.delay={dist="lognormal"}', "network.delay"),
        ('network.links=[{match="leader->f9",duplicate=0.1}]', "network.links.0.match"),
        ('network.delay={dist="empirical",file="missing.csv"}', "network.delay.file"),
    ],
)
def test_cli_config_errors_exit_2_with_one_line(override, field):
    res = CliRunner().invoke(cli, ["sim", "paper_4_3", "--quiet", "--set", override])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and f"error: {field}" in lines[0]


def test_the_documented_network_example_is_a_valid_scenario(configs):
    import re
    import tomllib

    doc = (configs.parent / "docs" / "network.md").read_text()
    raw = tomllib.loads((configs / "paper_4_3.toml").read_text())
    raw["network"] = tomllib.loads(re.search(r"```toml\n(.*?)```", doc, re.S)[1])["network"]
    scn = scenario_from_dict(raw)
    assert [t for t, _ in scn.link_schedule("f1", "f3")] == [0.0, 20.0, 25.0]
    assert scn.link_setup("leader", "f2").loss.model == "gilbert_elliott"
