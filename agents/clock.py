"""Skewed software clock of one robot (docs/architecture.md, "Clocks").

A robot carries two readings of one imperfect oscillator:

* ``mono(T)``  -- the oscillator itself: rate ``1 + drift`` against true time ``T``.
  It paces the control loop, so drift changes the real sampling period, while a
  step of the wall clock does not disturb loop timing.
* ``local(T)`` -- the wall clock the robot stamps its messages with (``stime``):
  ``mono(T) + offset + sum(steps so far)``.

Both are piecewise linear in ``T`` and computed purely from the configuration:
no process ever reads another process's clock.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class ClockEvent:
    """At true time ``at_s``: step the wall clock by ``step_s`` and/or change the drift."""

    at_s: float
    step_s: float = 0.0
    drift_ppm: float | None = None  # None keeps the current drift


@dataclass(frozen=True)
class SkewedClock:
    """``local(T) = mono(T) + offset + steps``, ``d mono/dT = 1 + drift_ppm·1e-6``."""

    offset_s: float = 0.0
    drift_ppm: float = 0.0
    events: tuple[ClockEvent, ...] = ()
    # Derived breakpoints: true times, mono readings, rates, cumulative steps per segment.
    _t: list[float] = field(init=False, repr=False)
    _mono: list[float] = field(init=False, repr=False)
    _rate: list[float] = field(init=False, repr=False)
    _step: list[float] = field(init=False, repr=False)
    _mono_starts: list[float] = field(init=False, repr=False)  # mono at each segment start

    def __post_init__(self) -> None:
        events = sorted(self.events, key=lambda e: e.at_s)
        t, mono, rate, step = [-math.inf], [0.0], [1.0 + self.drift_ppm * 1e-6], [0.0]
        for ev in events:
            mono_at = self._mono_in_segment(t, mono, rate, len(t) - 1, ev.at_s)
            new_rate = rate[-1] if ev.drift_ppm is None else 1.0 + ev.drift_ppm * 1e-6
            t.append(ev.at_s)
            mono.append(mono_at)
            rate.append(new_rate)
            step.append(step[-1] + ev.step_s)
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_mono", mono)
        object.__setattr__(self, "_rate", rate)
        object.__setattr__(self, "_step", step)
        # Segment i spans mono readings [mono_i, mono_{i+1}); segment 0 is anchored at T=0.
        object.__setattr__(self, "_mono_starts", [0.0, *mono[1:]])

    @staticmethod
    def _mono_in_segment(
        t: list[float], mono: list[float], rate: list[float], i: int, true_s: float
    ) -> float:
        if i == 0:  # the first segment is anchored at T = 0, mono = 0
            return rate[0] * true_s
        return mono[i] + rate[i] * (true_s - t[i])

    def _segment(self, true_s: float) -> int:
        return bisect.bisect_right(self._t, true_s) - 1

    def mono(self, true_s: float) -> float:
        """Oscillator reading at true time ``true_s`` (paces the loop)."""
        return self._mono_in_segment(self._t, self._mono, self._rate, self._segment(true_s), true_s)

    def local(self, true_s: float) -> float:
        """Wall-clock reading at true time ``true_s`` (stamps messages)."""
        return self.mono(true_s) + self.offset_s + self._step[self._segment(true_s)]

    def true_at_mono(self, mono_s: float) -> float:
        """Inverse of :meth:`mono` (monotonic, so unique)."""
        i = max(0, bisect.bisect_right(self._mono_starts, mono_s) - 1)
        if i == 0:
            return mono_s / self._rate[0]
        return self._t[i] + (mono_s - self._mono[i]) / self._rate[i]


def first_tick_mono(clock: SkewedClock, period_s: float, start_true_s: float) -> float:
    """Oscillator reading of a robot's first sampling instant after ``start_true_s``.

    A robot samples when its wall clock crosses a multiple of ``period_s``; this gives
    every robot a phase of its own, set by its clock offset, as on a real fleet.
    """
    local_now = clock.local(start_true_s)
    wait_s = math.ceil(local_now / period_s) * period_s - local_now
    return clock.mono(start_true_s) + wait_s
