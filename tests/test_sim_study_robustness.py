"""``synform study robustness`` on a tiny grid: one key over values, seeds and variants, each
run reduced to what a robustness table needs."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from synform.cli.main import cli
from synform.sim.robustness import grid, parse_variant, run_study, split_top_level

# A short run of the paper's line, interpreted (nothing to compile in a test).
BASE = ("duration_s=12.0", "controller.codegen=false")


def test_the_grid_is_variant_by_value_by_seed_with_the_sweep_last() -> None:
    points = grid("controller.horizon", ["5", "10"], [1, 2], BASE, {"a": ("x=1",), "b": ()})
    assert len(points) == 8
    assert points[0].sets == (*BASE, "x=1", "controller.horizon=5")
    assert [(p.variant, p.value, p.seed) for p in points[:3]] == [
        ("a", "5", 1),
        ("a", "5", 2),
        ("a", "10", 1),
    ]


def test_variants_and_values_split_at_top_level_commas_only() -> None:
    assert split_top_level("[1,2,3],[4,5,6]") == ["[1,2,3]", "[4,5,6]"]
    assert split_top_level('"a,b",c') == ['"a,b"', "c"]
    assert parse_variant("x10=controller.q=[8,8,4],controller.r=[2,2]") == (
        "x10",
        ("controller.q=[8,8,4]", "controller.r=[2,2]"),
    )
    for bad in ("noequals", "=a=1", "name=", "name=novalue"):
        with pytest.raises(ValueError, match="--variant"):
            parse_variant(bad)


def test_a_tiny_sweep_reports_settling_errors_collisions_and_solver_counters() -> None:
    """The paper's line, f1 from its start, over two horizons: short runs in which the
    formation settles (or not) as the sim says; the reduction must agree with the runs."""
    res = run_study("paper_4_1_line", "controller.horizon", ["5", "10"], [1], BASE)
    cells = res["results"]["base"]
    assert list(cells) == ["5", "10"]
    for cell in cells.values():
        (run,) = cell["runs"]
        assert cell["all_settled"] is run["all_settled"]
        assert cell["collisions"] == run["collisions"] == 0
        assert set(cell["counters"]) >= {"solver_unconverged", "solver_fallbacks", "solver_brakes"}
        if cell["all_settled"]:
            assert 0.0 <= cell["settle_time_s"] <= 12.0
            assert cell["max_error_after_settle_m"] >= 0.0 and cell["steady_rms_m"] >= 0.0
        else:
            assert cell["settle_time_s"] is None
    assert cells["10"]["all_settled"]  # the shipped horizon settles this run within 12 s


def test_the_cli_writes_json_and_names_a_bad_key(tmp_path) -> None:
    out = tmp_path / "r.json"
    args = ["study", "robustness", "paper_4_1_line", "--param", "controller.horizon"]
    sets = [a for s in BASE for a in ("--set", s)]
    res = CliRunner().invoke(cli, [*args, "--values", "10", "--seeds", "1", "--quiet",
                                   *sets, "--json", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["results"]["base"]["10"]["seeds"] == [1]
    bad = CliRunner().invoke(cli, [*args[:3], "--param", "controller.horizn", "--values", "5"])
    assert bad.exit_code == 2 and "horizn" in bad.output
    bad = CliRunner().invoke(cli, [*args, "--values", "5", "--variant", "oops"])
    assert bad.exit_code == 2 and "--variant" in bad.output
