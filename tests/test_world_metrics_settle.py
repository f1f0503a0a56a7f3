"""The settle, steady-state, chain and sync metrics on hand-made series: every branch."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from synform.sim_world.metrics import (
    SUSTAIN_S,
    chain_errors_m,
    longest_run_s,
    max_error_after_settle_m,
    run_metrics,
    settle_time_s,
    steady_rms_m,
    sustained_start,
    sync_figures,
)
from synform.sim_world.records import TickRecord, WorldSamples
from synform.sim_world.run_spec import RobotSpec, RunSpec

T = np.arange(0.0, 10.0, 0.1)
EMPTY = np.array([])


def test_the_largest_error_after_first_settling_counts_a_later_excursion() -> None:
    err = np.where(T < 3.0, 2.0, 0.01)
    err[60:65] = 0.25  # a burst at 6 s pushes the follower out of its band and back
    assert max_error_after_settle_m(err, 0.1) == 0.25
    assert settle_time_s(T, err, 0.1) == T[65]  # it left and returned: settled on return


def test_it_is_none_for_a_follower_that_never_settled() -> None:
    err = np.full(T.size, 0.5)
    assert max_error_after_settle_m(err, 0.1) is None
    assert settle_time_s(T, err, 0.1) is None


def test_a_follower_above_at_the_last_sample_has_not_settled() -> None:
    err = np.full(T.size, 0.01)
    err[-1] = 0.1  # the threshold itself is not below it
    assert settle_time_s(T, err, 0.1) is None
    assert max_error_after_settle_m(err, 0.1) == 0.1


def test_a_follower_settled_from_the_start_reports_its_largest_error() -> None:
    err = 0.05 + 0.01 * np.sin(T)
    assert settle_time_s(T, err, 0.1) == T[0]
    assert max_error_after_settle_m(err, 0.1) == float(err.max())


def test_an_empty_series_has_no_figures() -> None:
    assert settle_time_s(EMPTY, EMPTY, 0.1) is None
    assert steady_rms_m(EMPTY, EMPTY, 5.0) is None
    assert max_error_after_settle_m(EMPTY, 0.1) is None


def test_steady_rms_is_over_the_last_window_only() -> None:
    err = np.where(T < 5.0, 3.0, 0.2)
    err[T >= 8.0] = 0.4
    # The last 2 s (t ≥ 7.9): one sample of 0.2, twenty of 0.4.
    expected = math.sqrt((0.2**2 + 20 * 0.4**2) / 21)
    assert steady_rms_m(T, err, 2.0) == pytest.approx(expected)
    assert steady_rms_m(T, err, 100.0) == pytest.approx(math.sqrt(np.mean(err**2)))
    assert steady_rms_m(T[:1], err[:1], 2.0) == 3.0  # a single sample


def test_a_sustained_alignment_starts_after_the_last_short_one() -> None:
    good = np.ones(T.size, dtype=bool)
    good[:10] = False
    good[20:22] = False  # aligned 1.0-1.9 s only: not sustained
    assert sustained_start(T, good, 5.0) == 22
    assert sustained_start(T, np.zeros(T.size, dtype=bool), 5.0) is None
    tail = np.zeros(T.size, dtype=bool)
    tail[-3:] = True  # aligned to the end, shorter than 5 s: as sustained as the run allows
    assert sustained_start(T, tail, 5.0) == T.size - 3
    tail[-1] = False
    assert sustained_start(T, tail, 5.0) is None
    assert sustained_start(EMPTY, np.array([], dtype=bool), 5.0) is None


def test_longest_run_counts_runs_and_an_open_end() -> None:
    bad = np.zeros(T.size, dtype=bool)
    bad[10:13] = True
    bad[50:60] = True
    assert longest_run_s(T, bad, 0.1) == (pytest.approx(1.0), 2, False)
    bad[-2:] = True  # 0.2 s open at the end: shorter than 1.0 s
    assert longest_run_s(T, bad, 0.1) == (pytest.approx(1.0), 3, False)
    bad[-15:] = True
    assert longest_run_s(T, bad, 0.1) == (pytest.approx(1.5), 3, True)
    assert longest_run_s(T, np.zeros(T.size, dtype=bool), 0.1) == (0.0, 0, False)


def tick(t: float, phase: float | None) -> TickRecord:
    return TickRecord("f", round(t / 0.1), t, t, 0, 0, 0, 1, 0, 0, 0, 0, "control", "fresh",
                      0, 0.0, 0, False, phase, None)  # fmt: skip


def test_sync_time_is_the_start_of_the_sustained_alignment_with_outages_after() -> None:
    t = np.arange(0.0, 40.0, 0.1)
    phase: list[float | None] = [0.5] * t.size
    for i in range(10, 15):
        phase[i] = 0.01  # aligned for 0.5 s at 1 s: not sustained
    for i in range(30, t.size):
        phase[i] = -0.02
    for i in range(200, 203):
        phase[i] = None  # no estimate: misaligned
    for i in range(300, 310):
        phase[i] = 0.15
    phase[350] = 0.07
    m = sync_figures([tick(float(x), p) for x, p in zip(t, phase, strict=True)], 0.1)
    assert m["sync_time_s"] == pytest.approx(3.0)
    assert m["sync_outages"] == 2 and m["sync_max_outage_s"] == pytest.approx(1.0)
    assert m["phase_error_ms_max_after_10s"] == pytest.approx(150.0)
    assert m["phase_error_ms_p50_after_10s"] == pytest.approx(20.0)
    never = sync_figures([tick(float(x), 0.5) for x in t], 0.1)
    assert never == {"sync_time_s": None, "sync_outages": None, "sync_max_outage_s": None}
    short = sync_figures([tick(float(x), 0.0) for x in t[:50]], 0.1)  # a 5 s run
    assert short["sync_time_s"] == 0.0 and "phase_error_ms_max_after_10s" not in short
    assert SUSTAIN_S == 5.0


def chain_spec(**kw) -> RunSpec:
    half = math.pi / 2
    return RunSpec(
        "chain",
        0.1,
        1.0,
        {
            "root": RobotSpec((0.0, 0.0, 0.0)),
            "a": RobotSpec((-1.0, 0.0, 0.0), "root", rho_m=1.0, phi_rad=0.0, delay_mode="envelope"),
            "b": RobotSpec((-1.0, -1.0, 0.0), "a", rho_m=1.0, phi_rad=half, delay_mode="envelope"),
        },
        **kw,
    )


def test_chain_error_composes_slots_from_the_root_not_from_the_robots() -> None:
    """a sits 0.3 m behind its slot; b sits exactly in its slot behind a. The per-link error
    of b is 0, its chain error the 0.3 m that a's error passes down."""
    spec = chain_spec()
    poses = {
        "root": [(0.0, 0.0, 0.0)] * 3,
        "a": [(-1.3, 0.0, 0.0)] * 3,
        "b": [(-1.3, -1.0, 0.0)] * 3,
    }
    samples = WorldSamples(
        t_s=[0.0, 0.5, 1.0], poses=poses, formation_error_m={"a": [0.3] * 3, "b": [0.0] * 3}
    )
    chain = chain_errors_m(spec, samples)
    assert set(chain) == {"a", "b"}
    assert np.allclose(chain["a"], 0.3) and np.allclose(chain["b"], 0.3)
    m = run_metrics(spec, "sim", 0, 1.0, {}, samples, {})["robots"]
    assert m["b"]["final_error_m"] == 0.0 and m["b"]["chain_error_final_m"] == pytest.approx(0.3)
    assert m["b"]["settle_time_s"] == 0.0 and m["b"]["chain_error_settle_time_s"] is None
    assert m["a"]["chain_error_steady_rms_m"] == pytest.approx(m["a"]["steady_rms_m"])
    assert m["b"]["chain_error_max_after_settle_m"] is None
    assert m["root"]["chain_error_final_m"] is None  # the root has no slot
    assert m["b"]["envelope_bound_violations"] is None  # no shell checked it here
    assert m["b"]["sync_time_s"] is None and m["b"]["sync_outages"] is None


def test_the_settle_band_is_strict_and_starts_at_the_first_sample_below() -> None:
    err = np.array([0.5, 0.1, 0.05, 0.01, 0.01])  # 0.1 is not below a 0.1 m threshold
    assert max_error_after_settle_m(err, 0.1) == 0.05  # from the first below on
    assert settle_time_s(T[:5], err, 0.1) == T[2]


def test_a_sustained_alignment_is_one_of_at_least_the_span_not_shorter() -> None:
    t = np.round(np.arange(0.0, 20.0, 0.5), 6)
    good = np.ones(t.size, dtype=bool)
    good[9] = False  # 0-4 s: a 4 s run, too short
    good[20] = False  # 5-9.5 s: 4.5 s, too short
    good[32] = False  # 10.5-15.5 s: exactly 5 s, sustained
    assert sustained_start(t, good, 5.0) == 21


def test_an_outage_open_at_the_end_runs_one_period_past_the_last_instant() -> None:
    t = np.arange(0.0, 30.0, 0.1)
    phase = [0.0] * t.size
    phase[-20:] = [0.5] * 20  # misaligned for the last 2 s
    m = sync_figures([tick(float(x), p) for x, p in zip(t, phase, strict=True)], 0.1)
    assert m["sync_outages"] == 1 and m["sync_max_outage_s"] == pytest.approx(2.0)
    bad = np.zeros(t.size, dtype=bool)
    bad[10:20] = bad[-10:] = True  # a closed run and an open one of the same length
    assert longest_run_s(t, bad, 0.1)[2] is True


def test_chain_error_turns_each_slot_with_the_roots_heading() -> None:
    """The root heads 90° (+y): a's slot is 1 m behind it, at −y, and b's slot is turned
    by the root's heading too, whatever a's own heading is (0 here)."""
    spec = chain_spec()
    th = math.pi / 2
    root = (0.0, 0.0, th)
    a_slot = (0.0, -1.0)
    b_slot = (a_slot[0] - math.cos(math.pi / 2 + th), a_slot[1] - math.sin(math.pi / 2 + th))
    poses = {"root": [root], "a": [(*a_slot, 0.0)], "b": [(b_slot[0] + 0.2, b_slot[1], 0.0)]}
    samples = WorldSamples(t_s=[0.0], poses=poses, formation_error_m={"a": [0.0], "b": [0.0]})
    chain = chain_errors_m(spec, samples)
    assert chain["a"][0] == pytest.approx(0.0, abs=1e-12)
    assert chain["b"][0] == pytest.approx(0.2)


def test_run_figures_count_what_the_ticks_and_counters_say() -> None:
    spec = chain_spec(settle_threshold_m=0.1)
    t = [0.0, 0.5, 1.0]
    poses = {
        "root": [(0.0, 0.0, 0.0)] * 3,
        "a": [(-1.0, 0.0, 0.0)] * 3,
        "b": [(-1.0, -1.0, 0.0)] * 3,
    }
    samples = WorldSamples(
        t_s=t, poses=poses, formation_error_m={"a": [0.5, 0.05, 0.0], "b": [0.5, 0.5, 0.0]}
    )
    ticks = [tick(0.0, None), tick(0.1, 0.0), tick(0.2, 0.0)]
    braked = replace(ticks[2], action="brake", v_cmd=0.5)
    counters = {"b": {"miss": 1, "stale": 2, "stopping": 4, "syn_points": 3}}
    m = run_metrics(spec, "sim", 5, 1.0, {"b": [*ticks[:2], braked]}, samples, counters)
    b = m["robots"]["b"]
    assert (b["buffer_misses"], b["syn_points"], b["brake_ticks"], b["ticks"]) == (7, 3, 1, 3)
    assert b["max_abs_v"] == 1.0 and b["max_abs_dv_dt"] == pytest.approx(10.0)  # from rest
    assert m["robots"]["a"]["settle_time_s"] == 0.5 and b["settle_time_s"] == 1.0
    assert m["all_settled"] and m["formation_settle_time_s"] == 1.0
    assert m["robots"]["a"]["buffer_misses"] == 0 and m["robots"]["a"]["ticks"] == 0
    samples.formation_error_m["b"][-1] = 0.5
    m = run_metrics(spec, "sim", 5, 1.0, {}, samples, {})
    assert not m["all_settled"] and m["formation_settle_time_s"] is None
