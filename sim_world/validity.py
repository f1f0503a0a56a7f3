"""Whether a real-time run measured the algorithm or the machine (docs/validity.md).

A run is *valid* where every robot met its sampling instants with its pose, in time, and
the emulator applied the configured delays: only then do its numbers describe the
formation control, not a machine that could not keep up. The shells measure (the world
sees every instant, the emulator every delivery, ``/proc`` the CPU); this module judges,
per window of true time, so that a short overload is reported with its time window and the
share of the run it spoiled, not as a failure of the whole run.

Pure: every measurement is an argument.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass

from synform.messages import Telemetry
from synform.sim_world.records import TickRecord

WINDOW_S = 2.0  # the judgement's grain: a 2 s noisy neighbour spoils one or two windows
# A counted fraction needs at least this many events in its window to break its bound: one
# late wake-up among a small fleet's 60 instants is chance, three are a pattern.
MIN_EVENTS = 3
MAX_FRACTION = 0.01  # of a window's instants: without their pose, overrun, woken late
CPU_SATURATED = 0.95  # of the usable cores: the cause named beside a broken bound
DELIVERY = "emulator delivery p99"  # the one reason measured in ms, not a fraction


@dataclass(frozen=True, slots=True)
class Bounds:
    """What a valid window stays within (derived in docs/validity.md)."""

    without_pose: float  # fraction of due instants without their pose in time
    deadline_misses: float  # fraction of instants that overran their period
    late_wakeup_ms: float  # an instant woken later than this counts as late ...
    late_wakeups: float  # ... and at most this fraction may be
    delivery_error_ms_p99: float  # the emulator's delivery error against the configured delay
    cpu_saturated: float  # machine busy fraction named as the cause

    @classmethod
    def for_period(cls, period_s: float) -> Bounds:
        tenth_ms = 1e3 * period_s / 10  # a tenth of a period: 10 ms at 10 Hz
        return cls(MAX_FRACTION, MAX_FRACTION, tenth_ms, MAX_FRACTION, tenth_ms, CPU_SATURATED)


@dataclass(frozen=True, slots=True)
class Span:
    """One measurement over ``[from_s, to_s)`` of true time (an emulator stats window, a
    CPU reading): ``value``, the number of samples behind it and, of a delivery window,
    how many broke the delivery bound (None: not counted)."""

    from_s: float
    to_s: float
    value: float | None
    n: int = 1
    late: int | None = None


@dataclass(slots=True)
class Window:
    """The counts of one window of the run."""

    from_s: float
    to_s: float
    due: int = 0  # sampling instants due (of robots whose agent was alive)
    without_pose: int = 0  # no pose in time, or no record at all (not run, or lost)
    deadline_misses: int = 0
    late_wakeups: int = 0
    delivery_error_ms_p99: float | None = None  # the worst emulator window ending in it
    deliveries: int = 0  # of the emulator windows ending in it
    late_deliveries: int | None = None  # of those, later than the bound (None: not counted)
    cpu_busy: float | None = None  # the busiest CPU reading overlapping it


def down_intervals(events: Iterable[Mapping], duration_s: float) -> dict[str, list[tuple]]:
    """Per robot, when its agent was gone (``robot_lost`` to ``robot_alive``): its missing
    instants there are a fault of the run, not the machine's."""
    out: dict[str, list[tuple[float, float]]] = {}
    lost: dict[str, float] = {}
    for e in sorted(events, key=lambda e: e["t_s"]):
        rid = e.get("robot")
        if e["event"] == "robot_lost" and rid not in lost:
            lost[rid] = float(e["t_s"])
        elif e["event"] == "robot_alive" and rid in lost:
            out.setdefault(rid, []).append((lost.pop(rid), float(e["t_s"])))
    for rid, t in lost.items():
        out.setdefault(rid, []).append((t, duration_s))
    return out


def _unrecorded(rows: Sequence[TickRecord], duration_s: float, period_s: float) -> Iterator[float]:
    """The true times of a robot's instants that no row records: before its first, between
    two (steps skipped; across a restart, whose steps start again, by time) and after its
    last (up to the run's last period, whose command may still have been on its way when
    the world stopped). A robot without any row missed every instant."""
    eps = 1e-9
    if not rows:
        yield from (k * period_s for k in range(math.floor(duration_s / period_s + eps)))
        return
    first, last = rows[0], rows[-1]
    for k in range(1, math.floor(first.t_true_s / period_s + eps) + 1):
        yield first.t_true_s - k * period_s
    for a, b in itertools.pairwise(rows):
        gap = b.step - a.step if b.step > a.step else round((b.t_true_s - a.t_true_s) / period_s)
        for k in range(1, gap):
            yield a.t_true_s + k * period_s
    for k in range(1, math.floor((duration_s - period_s - last.t_true_s) / period_s + eps) + 1):
        yield last.t_true_s + k * period_s


def _first_row_from(rows: Sequence[TickRecord], t_s: float, duration_s: float) -> float:
    return next((r.t_true_s for r in rows if r.t_true_s >= t_s), duration_s)


def _down(intervals: Sequence[tuple[float, float]], t: float) -> bool:
    return any(a <= t < b for a, b in intervals)


def windows(
    duration_s: float,
    period_s: float,
    ticks: Mapping[str, Sequence[TickRecord]],
    telemetry: Mapping[str, Sequence[Telemetry]],
    down: Mapping[str, Sequence[tuple[float, float]]],
    bounds: Bounds,
    delivery: Sequence[Span] = (),
    cpu: Sequence[Span] = (),
    window_s: float = WINDOW_S,
) -> list[Window]:
    """Bin the run's instants into windows of ``window_s``.

    An instant is due every period of every robot, except while its agent was gone; it is
    without its pose if its agent reported ``no_pose`` or nothing was recorded for it (a
    step the world never saw: skipped after an overrun, or its command lost)."""
    n = max(1, math.ceil(duration_s / window_s - 1e-9))
    out = [Window(i * window_s, min(duration_s, (i + 1) * window_s)) for i in range(n)]

    def at(t: float) -> Window | None:
        return out[min(n - 1, int(t // window_s))] if 0 <= t <= duration_s + period_s else None

    for rid, rows in ticks.items():
        # Gone until its agent's first instant back: a restarted process starting up is
        # the fault's, not the machine's.
        gone = [(a, _first_row_from(rows, b, duration_s)) for a, b in down.get(rid, ())]
        for t in _unrecorded(rows, duration_s, period_s):
            if (w := at(t)) is not None and not _down(gone, t):
                w.due += 1
                w.without_pose += 1
        for r in rows:
            if (w := at(r.t_true_s)) is None:
                continue
            w.due += 1
            w.without_pose += r.action == "no_pose"
            w.late_wakeups += r.jitter_ms is not None and r.jitter_ms > bounds.late_wakeup_ms
        times = {r.step: r.t_true_s for r in rows}
        prev = 0
        for tel in telemetry.get(rid, ()):  # cumulative per process: a restart starts over
            more = (
                tel.deadline_misses - prev if tel.deadline_misses >= prev else tel.deadline_misses
            )
            prev = tel.deadline_misses
            if more and tel.step in times and (w := at(times[tel.step])) is not None:
                w.deadline_misses += more
    for s in delivery:  # an emulator window belongs to the judgement window it ends in
        if s.value is None or (w := at(min(s.to_s, duration_s))) is None:
            continue
        w.delivery_error_ms_p99 = max(w.delivery_error_ms_p99 or s.value, s.value)
        w.deliveries += s.n
        if s.late is not None:
            w.late_deliveries = (w.late_deliveries or 0) + s.late
    for w in out:
        w.cpu_busy = _worst(cpu, w)
    return out


def _worst(spans: Sequence[Span], w: Window) -> float | None:
    vals = [
        s.value for s in spans if s.value is not None and s.from_s < w.to_s and s.to_s > w.from_s
    ]
    return max(vals) if vals else None


def _broken(w: Window, b: Bounds) -> list[tuple[str, float, float]]:
    """(what, measured, bound) of every bound ``w`` broke."""
    out = []
    for what, count, bound in (
        ("instants without their pose", w.without_pose, b.without_pose),
        ("instants over their deadline", w.deadline_misses, b.deadline_misses),
        (f"instants woken later than {b.late_wakeup_ms:g} ms", w.late_wakeups, b.late_wakeups),
    ):
        if w.due and count >= MIN_EVENTS and count / w.due > bound:
            out.append((what, count / w.due, bound))
    d, late = w.delivery_error_ms_p99, w.late_deliveries
    if late is not None:  # counted: like the instants, a few among few are chance
        broke = late >= MIN_EVENTS and late > MAX_FRACTION * w.deliveries
    else:
        broke = d is not None and d > b.delivery_error_ms_p99
    if broke and d is not None:
        out.append((DELIVERY, d, b.delivery_error_ms_p99))
    return out


def _merge(items: list[tuple[str, float, float, float, float]]) -> list[dict]:
    """Consecutive windows breaking the same bound as one entry (its worst value)."""
    out: list[dict] = []
    for what, measured, bound, a, b in sorted(items, key=lambda x: (x[0], x[3])):
        last = out[-1] if out else None
        if last is not None and last["what"] == what and abs(last["to_s"] - a) < 1e-9:
            last["measured"], last["to_s"] = max(last["measured"], measured), b
        else:
            out.append({"what": what, "measured": measured, "bound": bound, "from_s": a, "to_s": b})
    return sorted(out, key=lambda r: (r["from_s"], r["what"]))


def judge(ws: Sequence[Window], bounds: Bounds) -> dict:
    """The metrics' ``validity`` section: ``valid``, ``reasons`` (each ``what``,
    ``measured``, ``bound``, ``from_s``, ``to_s``), ``affected_fraction`` (of the run's
    time in windows that broke a bound), ``causes`` (the CPU saturated in those windows)
    and ``windows_s``."""
    broken = [(w, _broken(w, bounds)) for w in ws]
    reasons = _merge([(*r, w.from_s, w.to_s) for w, rs in broken for r in rs])
    bad = [w for w, rs in broken if rs]
    total = sum(w.to_s - w.from_s for w in ws)
    causes = _merge([
        ("machine CPU busy", w.cpu_busy, bounds.cpu_saturated, w.from_s, w.to_s)
        for w in bad if w.cpu_busy is not None and w.cpu_busy >= bounds.cpu_saturated
    ])  # fmt: skip
    return {
        "valid": not reasons,
        "reasons": reasons,
        "affected_fraction": sum(w.to_s - w.from_s for w in bad) / total if total > 0 else 0.0,
        "causes": causes,
        "window_s": ws[0].to_s - ws[0].from_s if ws else None,
    }


def verdict_line(validity: Mapping, robots: int) -> str:
    """One line for a summary: what broke, where, and why, or that the run is valid."""
    if validity["valid"]:
        return "run valid: every instant with its pose in time, delays as configured"
    parts = []
    for r in validity["reasons"]:
        m = r["measured"]
        shown = (
            f"{r['what']} {m:.3g} ms > {r['bound']:g} ms"
            if r["what"] == DELIVERY
            else f"{100 * m:.0f} % of {r['what']}"
        )
        parts.append(f"{shown} ({r['from_s']:g}–{r['to_s']:g} s)")
    line = f"run INVALID over {100 * validity['affected_fraction']:.0f} % of it: "
    line += "; ".join(parts)
    if validity.get("causes"):
        line += f" — the machine could not keep up with {robots} robots"
    return line
