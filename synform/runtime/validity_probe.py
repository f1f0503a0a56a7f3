"""What the world measures, while the run goes, for the run's validity (docs/validity.md).

The world's record already holds every instant (with or without its pose, the agents'
wake-up lateness and deadline misses); this shell adds what only the running system can
see: the emulator's delivery error per stats window, placed at the true time the world
received it, and the machine's CPU from ``/proc/stat`` once a second. At the end
:func:`synform.sim_world.validity.judge` turns it all into the ``validity`` section.
"""

from __future__ import annotations

from pathlib import Path

from synform.sim_world.ground_truth import RunRecord
from synform.sim_world.validity import Bounds, Span, down_intervals, judge, windows

CPU_EVERY_S = 1.0
MAX_SPANS = 100_000  # a day of one reading a second: memory stays bounded
PROC_STAT = Path("/proc/stat")


def machine_jiffies() -> tuple[float, float] | None:
    """(busy, total) CPU jiffies of the whole machine; None where ``/proc`` is missing."""
    try:
        vals = [int(v) for v in PROC_STAT.read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    idle = vals[3] + vals[4]  # idle + iowait
    return float(sum(vals) - idle), float(sum(vals))


class ValidityProbe:
    """Fed by the world (under its lock, in true time); judges at the end."""

    def __init__(self, period_s: float) -> None:
        self.bounds = Bounds.for_period(period_s)
        self.delivery: list[Span] = []
        self.cpu: list[Span] = []
        self._stats_at: dict[str, float] = {}  # per shard: true time of its last stats
        self._cpu_at: tuple[float, tuple[float, float]] | None = None

    def emulator_stats(self, shard: str, stats: dict, t_s: float) -> None:
        """A shard's periodic stats arrived at true time ``t_s``: its window's error."""
        start = self._stats_at.get(shard)
        self._stats_at[shard] = t_s
        win = stats.get("lateness_window_ms")
        if start is None or win is None or win["p99"] is None or len(self.delivery) >= MAX_SPANS:
            return
        self.delivery.append(Span(start, t_s, win["p99"], win["n"], win.get("over")))

    def tick(self, t_s: float) -> None:
        """Once a period: a CPU reading every ``CPU_EVERY_S``."""
        if self._cpu_at is not None and t_s - self._cpu_at[0] < CPU_EVERY_S:
            return
        now = machine_jiffies()
        if now is None:
            return
        if self._cpu_at is not None and len(self.cpu) < MAX_SPANS:
            t0, (busy0, total0) = self._cpu_at
            if now[1] > total0:
                self.cpu.append(Span(t0, t_s, (now[0] - busy0) / (now[1] - total0)))
        self._cpu_at = (t_s, now)

    def judge(self, rec: RunRecord, duration_s: float, period_s: float) -> dict:
        ws = windows(
            duration_s, period_s, rec.ticks, rec.telemetry,
            down_intervals(rec.events, duration_s), self.bounds, self.delivery, self.cpu,
        )  # fmt: skip
        return judge(ws, self.bounds)
