"""Chaos plans, recovery and the world's actuator watchdog, pure."""

from __future__ import annotations

from pathlib import Path

import pytest

from synform import assembly
from synform.messages import CommandMsg
from synform.scenario.chaos_plan import ChaosError, load_plan
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.ground_truth import GroundTruth
from synform.sim_world.recovery import recovery

REPO = Path(__file__).resolve().parents[1]
TRIO = load_scenario(resolve_scenario("chaos_trio"))


@pytest.mark.parametrize("name", ["trio", "soak"])
def test_the_bundled_plans_are_valid(name: str) -> None:
    scn = TRIO if name == "trio" else load_scenario(resolve_scenario("default"), ["duration_s=150"])
    plan = load_plan(REPO / "configs" / "chaos" / f"{name}.toml", scn)
    assert plan.fault and [f.at_s for f in plan.fault] == sorted(f.at_s for f in plan.fault)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            '[[fault]]\nkind = "kill"\ntarget = "f9"\nat_s = 1',
            "fault.0.target: 'f9' is not a robot",
        ),
        ('[[fault]]\nkind = "clock"\ntarget = "world"\nat_s = 1\nstep_s = 1', "fault.0.target"),
        ('[[fault]]\nkind = "clock"\ntarget = "f1"\nat_s = 1', "fault.0.step_s: a clock fault"),
        (
            '[[fault]]\nkind = "kill"\ntarget = "f1"\nat_s = 900',
            "fault.0.at_s: 900 s is not within",
        ),
        ('[[fault]]\nkind = "nap"\nat_s = 1', "fault.0"),
        ('[[fault]]\nkind = "flood"\nat_s = 1\nrate_hz = -1', "fault.0.rate_hz"),
        ("hold_s = 0", "hold_s"),
        ("bogus = 1", "bogus"),
        ("[[fault]", "not valid TOML"),
    ],
)
def test_a_bad_plan_is_one_line_naming_the_field(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ChaosError) as exc:
        load_plan(path, TRIO)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


T = [0.1 * k for k in range(201)]  # 0 .. 20 s


def _err(bad_from: float, bad_to: float) -> list[float]:
    return [0.5 if bad_from <= t < bad_to else 0.05 for t in T]


def test_recovery_is_the_first_time_the_formation_stays_under_the_threshold() -> None:
    r = recovery(T, {"f1": _err(5.0, 9.0), "f2": _err(5.0, 7.0)}, 5.0, 6.0, 0.2, 3.0)
    assert r["recovered_at_s"] == pytest.approx(9.0) and r["recovery_s"] == pytest.approx(4.0)
    assert r["peak_error_m"] == 0.5 and r["settled_before"] is True


def test_a_formation_that_never_left_recovers_at_once_and_one_that_never_returns_not() -> None:
    calm = recovery(T, {"f1": _err(0, 0)}, 5.0, 15.0, 0.2, 3.0)
    assert calm["recovery_s"] == 0.0
    lost = recovery(T, {"f1": _err(5.0, 99.0)}, 5.0, 5.0, 0.2, 3.0)
    assert lost["recovery_s"] is None and lost["recovered_at_s"] is None


def test_a_dip_under_the_threshold_shorter_than_the_hold_is_not_recovery() -> None:
    err = [e if not 8.0 <= t < 9.0 else 0.05 for t, e in zip(T, _err(5.0, 12.0), strict=True)]
    r = recovery(T, {"f1": err}, 5.0, 5.0, 0.2, 3.0)
    assert r["recovered_at_s"] == pytest.approx(12.0)


def test_a_lost_agents_robot_brakes_within_its_bounds() -> None:
    gt = GroundTruth(assembly.run_spec(TRIO))
    gt.command(CommandMsg("leader", 1, 0, 1.0, 0.4), 0.0)
    a = TRIO.controller.a_v_max_mps2 * TRIO.period_s
    assert gt.brake(0.1, ["leader"]) == ["leader"]
    assert gt.world.command("leader") == pytest.approx((1.0 - a, 0.0))
    assert gt.brake(0.2, ["leader"]) == []  # already stopping: named once
    assert gt.world.command("leader") == (0.0, 0.0)
    gt.command(CommandMsg("leader", 2, 0, 0.5, 0.0), 0.3)  # restarted: a new epoch commands
    assert gt.world.command("leader") == (0.5, 0.0) and not gt.watchdog_stops
