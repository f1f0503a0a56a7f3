"""What ``synform up`` shows: a live table from telemetry, and the runtime table at the end."""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping

from rich.table import Table

from synform import wire
from synform.messages import Telemetry
from synform.observe.summary import solver_outcomes
from synform.sim_world.validity import MAX_FRACTION, MIN_EVENTS, Bounds


def _f(v: float | None, fmt: str = "{:.2f}") -> str:
    return "-" if v is None or not math.isfinite(v) else fmt.format(v)


class LiveStatus:
    """The newest telemetry per robot and emulator statistics (fed from Zenoh threads)."""

    def __init__(self, robots: list[str], period_s: float = 0.1) -> None:
        self.robots = robots
        self.bounds = Bounds.for_period(period_s)
        self.alive: set[str] = set()
        self._last: dict[str, Telemetry] = {}
        self._emulator: dict[str, dict] = {}  # the last stats of each emulator shard
        self._lock = threading.Lock()
        self.bad_reports = 0

    def on_alive(self, key: str, alive: bool) -> None:
        name = key.split("/alive/", 1)[-1]
        with self._lock:
            (self.alive.add if alive else self.alive.discard)(name)

    def is_alive(self, name: str) -> bool:
        """``name``'s liveliness token is up (``emulator``, ``world``, ``agent/<robot>``)."""
        with self._lock:
            return name in self.alive

    def on_telemetry(self, key: str, payload: bytes) -> None:
        try:
            tel = wire.decode_telemetry(payload)
        except wire.WireError:
            self.bad_reports += 1
            return
        with self._lock:
            self._last[tel.robot] = tel

    def on_emulator_stats(self, key: str, payload: bytes) -> None:
        try:
            stats = wire.decode_emulator_stats(payload)
        except wire.WireError:
            self.bad_reports += 1
            return
        with self._lock:
            self._emulator[stats["shard"]] = stats

    def verdict(self) -> str | None:
        """``run INVALID now: …`` while the newest reports or the emulator's last window break
        a bound of docs/validity.md (the world judges the whole run at its end); else None."""
        with self._lock:
            last = dict(self._last)
            windows = [s.get("lateness_window_ms") for s in self._emulator.values()]
        parts = []
        p99 = [w["p99"] for w in windows if w and w["p99"] is not None]
        if p99 and max(p99) > self.bounds.delivery_error_ms_p99:
            parts.append(f"emulator delivery p99 {max(p99):.0f} ms > "
                         f"{self.bounds.delivery_error_ms_p99:g} ms")  # fmt: skip
        no_pose = sum(t.action == "no_pose" for t in last.values())
        if no_pose >= MIN_EVENTS and no_pose > MAX_FRACTION * len(self.robots):
            parts.append(f"{100 * no_pose / len(self.robots):.0f} % of robots' last instants "
                         "without their pose")  # fmt: skip
        return f"run INVALID now: {'; '.join(parts)}" if parts else None

    def line(self) -> str:
        """One line for logs: each robot's step, action and error as it sees it (and the
        run's verdict while it is invalid)."""
        with self._lock:
            last = dict(self._last)
        parts = []
        for rid in self.robots:
            tel = last.get(rid)
            if tel is None:
                parts.append(f"{rid} -")
                continue
            err = math.hypot(tel.error[0], tel.error[1]) if tel.error else None
            parts.append(f"{rid} #{tel.step} {tel.action} |e| {_f(err, '{:.2f}')}")
        verdict = self.verdict()
        return ", ".join(parts) + (f" — {verdict}" if verdict else "")

    def table(self, title: str) -> Table:
        t = Table(title=title)
        for col in (
            "robot", "alive", "step", "action", "status", "|e| m", "syn pts", "misses",
            "solve ms", "unconv/fb/brake", "pose rtt ms", "jitter ms", "overruns",
        ):  # fmt: skip
            t.add_column(col, justify="left" if col in ("robot", "action", "status") else "right")
        with self._lock:
            last = dict(self._last)
            alive = set(self.alive)
            em = wire.merge_emulator_stats(self._emulator) if self._emulator else None
        for rid in self.robots:
            tel = last.get(rid)
            up = "yes" if f"agent/{rid}" in alive else "no"
            if tel is None:
                t.add_row(rid, up, *["-"] * 11)
                continue
            err = math.hypot(tel.error[0], tel.error[1]) if tel.error else None
            t.add_row(
                rid,
                up,
                str(tel.step),
                tel.action,
                tel.status or "-",
                _f(err, "{:.3f}"),
                str(tel.counters.get("syn_points", 0)),
                str(tel.counters.get("miss", 0)),
                _f(tel.solve_ms),
                solver_outcomes(tel.counters),
                _f(tel.pose_rtt_ms),
                _f(tel.jitter_ms, "{:.3f}"),
                str(tel.deadline_misses),
            )
        if em is not None:
            late = em["lateness_ms"]
            sent = sum(c["relayed"] for c in em["relay"].values())
            t.caption = (
                f"emulator: {sent} messages relayed, delivery error p50/p99/max "
                f"{_f(late['p50'], '{:.3f}')}/{_f(late['p99'], '{:.3f}')}/"
                f"{_f(late['max'], '{:.3f}')} ms"
            )
        if (verdict := self.verdict()) is not None:
            t.caption = f"{t.caption or ''}\n{verdict}".lstrip()
        return t


def runtime_table(metrics: Mapping) -> Table:
    """Per process: CPU, peak RSS, loop jitter, pose round trip, overruns (from the world)."""
    t = Table(title="processes")
    for col in (
        "process", "pid", "cpu %", "peak rss MB", "jitter p99 ms", "pose rtt p99 ms",
        "tick p99 ms", "overruns", "delivery err p99 ms",
    ):  # fmt: skip
        t.add_column(col, justify="left" if col == "process" else "right")
    pids = metrics.get("processes", {})
    for name, r in metrics.get("runtime", {}).items():

        def p99(key: str, r: Mapping = r) -> str:
            return _f((r.get(key) or {}).get("p99"), "{:.3f}")

        shards = r.get("shards") or {}  # a mesh of emulators: one row, every shard's pid
        pid = " ".join(str(v["pid"]) for v in shards.values()) or str(pids.get(name, "-"))
        t.add_row(
            f"{name} ×{len(shards)}" if shards else name,
            pid,
            _f(r.get("cpu_pct"), "{:.1f}"),
            _f(r.get("max_rss_mb"), "{:.0f}"),
            p99("loop_jitter_ms"),
            p99("pose_rtt_ms"),
            p99("tick_ms"),
            str(r.get("deadline_misses", "-")),
            p99("delivery_error_ms"),
        )
    t.caption = "cpu %: CPU time during the run / its duration (start-up excluded)"
    return t
