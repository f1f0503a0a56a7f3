"""Scenario validation: every bad input is one line naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest
from scenario_text import star_robots

from synform.scenario.fields import ScenarioError
from synform.scenario.loading import bundled_scenarios, load_scenario, resolve_scenario

BASE = """
duration_s = 5.0
[network]
dmax_s = 0.5
delay = { dist = "uniform", min_s = 0.0, max_s = 0.5 }
""" + star_robots("f1", phi_deg=30.0)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_every_bundled_scenario_is_valid() -> None:
    names = bundled_scenarios()
    assert {"default", "paper_4_1_line", "paper_4_1_circle", "paper_4_2", "paper_4_3"} <= set(names)
    for path in names.values():
        load_scenario(path)


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ("colour = 3\n", "colour"),
        ("[robots.f2]\nleader = 'ghost'\nrho_m = 1.0\nphi_deg = 0.0\n", "robots.f2.leader"),
        (
            "[robots.f2]\nleader = 'f3'\nrho_m = 1.0\nphi_deg = 0.0\n"
            "[robots.f3]\nleader = 'f2'\nrho_m = 1.0\nphi_deg = 0.0\n",
            "cycle",
        ),
        ("[controller]\nhorizon = 3\n", "controller.horizon"),
        ("seed = -1\n", "seed"),
        ("[robots.f2]\nleader = 'leader'\nphi_deg = 0.0\n", "rho_m"),
        ("[robots.f2]\nleader = 'leader'\nrho_m = nan\nphi_deg = 0.0\n", "rho_m"),
        ("[robots.f2]\nleader = 'leader'\nrho_m = inf\nphi_deg = 0.0\n", "rho_m"),
        (
            "[robots.f2]\nleader = 'leader'\nrho_m = 1.0\nphi_deg = 0.0\ndelay_mode = 'x'\n",
            "robots.f2.delay_mode",
        ),
    ],
)
def test_invalid_scenarios_name_the_field(tmp_path: Path, patch: str, needle: str) -> None:
    # Top-level keys go before the first table, tables after everything.
    path = write(tmp_path, BASE + patch if patch.startswith("[") else patch + BASE)
    with pytest.raises(ScenarioError, match=needle) as exc:
        load_scenario(path)
    assert "\n" not in str(exc.value)


def test_dmin_above_dmax(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("dmax_s = 0.5", "dmax_s = 0.5\ndmin_s = 0.8"))
    with pytest.raises(ScenarioError, match="dmin_s"):
        load_scenario(path)


def test_uniform_min_above_max(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("min_s = 0.0, max_s = 0.5", "min_s = 0.4, max_s = 0.2"))
    with pytest.raises(ScenarioError, match="network.delay"):
        load_scenario(path)


def test_link_delays_must_respect_the_declared_bound(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("max_s = 0.5 }", "max_s = 0.9 }"))
    with pytest.raises(ScenarioError, match="declared"):
        load_scenario(path)


def test_overrides_use_the_same_validation(tmp_path: Path) -> None:
    path = write(tmp_path, BASE)
    scn = load_scenario(path, ["robots.f1.rho_m=2.5", "robots.f1.delay_mode=naive"])
    assert scn.robots["f1"].rho_m == 2.5 and scn.robots["f1"].delay_mode == "naive"
    with pytest.raises(ScenarioError, match="robots.f1.rho_m"):
        load_scenario(path, ["robots.f1.rho_m=-1"])
    with pytest.raises(ScenarioError, match="--set"):
        load_scenario(path, ["no_equals_sign"])


def test_horizon_can_be_extended_by_extrapolation(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "[controller]\nhorizon = 3\nextrapolation_steps = 2\n")
    assert load_scenario(path).controller.horizon == 3


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "[[[["))
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="bundled"):
        resolve_scenario("no_such_scenario")
