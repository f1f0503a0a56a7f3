"""Command rates (max_abs_dv_dt / dw_dt) are measured between consecutive instants of one run
of an agent, never across a gap or a restart; the root's delay_mode is the configured one."""

from __future__ import annotations

from synform import assembly
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.sim_world.ground_truth import new_samples
from synform.sim_world.metrics import robot_metrics
from synform.sim_world.records import TickRecord

SPEC = assembly.run_spec(load_scenario(resolve_scenario("paper_4_1_line")))


def _tick(step: int, t: float, v: float, w: float = 0.0) -> TickRecord:
    return TickRecord("f1", step, t, t, 0, 0, 0, v, w, None, None, None, "control", "fresh",
                      None, None, None, False, None, None)  # fmt: skip


def test_rates_skip_a_gap_and_a_restart() -> None:
    ticks = [
        _tick(0, 0.0, 0.1),  # from rest: 0.1 / 0.1 = 1 m/s²
        _tick(1, 0.1, 0.3, 0.05),  # +0.2: 2 m/s², 0.5 rad/s²
        _tick(2, 0.2, 0.4),
        _tick(9, 0.9, 1.9),  # after an outage of 6 instants: not a rate
        _tick(0, 5.0, 0.0),  # a restart: steps begin again, not a rate
        _tick(1, 5.1, 0.25, 0.1),  # 2.5 m/s², 1 rad/s²
    ]
    m = robot_metrics(SPEC, "f1", ticks, new_samples(SPEC), {})
    assert abs(m["max_abs_dv_dt"] - 2.5) < 1e-9
    assert abs(m["max_abs_dw_dt"] - 1.0) < 1e-9
    assert m["max_abs_v"] == 1.9


def test_the_roots_delay_mode_is_the_configured_one() -> None:
    m = robot_metrics(SPEC, "leader", [], new_samples(SPEC), {})
    assert m["delay_mode"] == SPEC.robots["leader"].delay_mode == "syn_point"
