"""Skewed clocks: offset, drift, steps; loop pacing ignores wall-clock steps."""

from __future__ import annotations

import pytest

from synform.agents.clock import ClockEvent, SkewedClock, first_tick_mono


def test_offset_and_drift() -> None:
    c = SkewedClock(offset_s=2.5, drift_ppm=100.0)
    assert c.local(0.0) == pytest.approx(2.5)
    assert c.local(1000.0) == pytest.approx(1000.1 + 2.5)
    assert c.true_at_mono(c.mono(123.4)) == pytest.approx(123.4)


def test_steps_move_the_wall_clock_but_not_the_oscillator() -> None:
    c = SkewedClock(events=(ClockEvent(at_s=10.0, step_s=5.0),))
    assert c.local(9.999) == pytest.approx(9.999)
    assert c.local(10.0) == pytest.approx(15.0)
    assert c.mono(20.0) == pytest.approx(20.0)


def test_drift_change_keeps_the_oscillator_continuous() -> None:
    c = SkewedClock(drift_ppm=0.0, events=(ClockEvent(at_s=10.0, drift_ppm=1e5),))
    assert c.mono(10.0) == pytest.approx(10.0)
    assert c.mono(20.0) == pytest.approx(10.0 + 11.0)
    for t in (-1.0, 3.0, 10.0, 17.0):
        assert c.true_at_mono(c.mono(t)) == pytest.approx(t)


def test_first_tick_falls_on_the_local_grid() -> None:
    c = SkewedClock(offset_s=1.37)
    m = first_tick_mono(c, 0.1, 0.0)
    t = c.true_at_mono(m)
    assert 0.0 <= t < 0.1
    assert c.local(t) == pytest.approx(1.4)
