"""The per-robot metrics summary: a terminal table for ``sim``/``up``, rows for ``report``."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from rich.table import Table

from synform.network_emulator.link_stats import LINK_COUNTERS
from synform.sim_world.validity import verdict_line


def _f(v: object, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def solver_outcomes(counters: Mapping[str, int]) -> str:
    """The MPC's unconverged instants, and how many of them fell back to the previous plan or
    braked (docs/control.md, "Converged or safe"): ``unconverged/fallbacks/brakes``."""
    keys = ("solver_unconverged", "solver_fallbacks", "solver_brakes")
    return "/".join(str(counters.get(k, 0)) for k in keys)


# (header, cell from the robot's metrics, left-aligned?)
COLUMNS: tuple[tuple[str, Callable[[Mapping], str], bool], ...] = (
    ("leader", lambda m: m["leader"] or "-", True),
    ("ctrl", lambda m: m["controller"], True),
    ("delay", lambda m: m["delay_mode"], True),
    ("settle s", lambda m: _f(m["settle_time_s"], "{:.1f}"), False),
    ("steady m", lambda m: _f(m["steady_rms_m"], "{:.3f}"), False),
    ("final m", lambda m: _f(m["final_error_m"], "{:.3f}"), False),
    ("settled max m", lambda m: _f(m.get("max_error_after_settle_m"), "{:.3f}"), False),
    ("max|dv/dt|", lambda m: _f(m["max_abs_dv_dt"]), False),
    ("max|dω/dt|", lambda m: _f(m["max_abs_dw_dt"]), False),
    ("sync s", lambda m: _f(m["sync_time_s"], "{:.1f}"), False),
    ("syn pts", lambda m: str(m["syn_points"]), False),
    ("misses", lambda m: str(m["buffer_misses"]), False),
    ("solve p50/p99 ms", lambda m: f"{_f(m['solve_ms_p50'])}/{_f(m['solve_ms_p99'])}", False),
    ("unconv/fb/brake", lambda m: solver_outcomes(m["counters"]), False),
)


def title(metrics: Mapping) -> str:
    return (
        f"{metrics['scenario']} ({metrics['shell']}, seed {metrics['seed']}, "
        f"{metrics['duration_s']:g} s)"
    )


def caption(metrics: Mapping) -> str:
    settled = metrics["formation_settle_time_s"]
    return (
        f"formation settled at {settled:.1f} s (threshold {metrics['settle_threshold_m']} m)"
        if settled is not None
        else "formation did not settle within the run"
    )


def invalid_banner(metrics: Mapping) -> str | None:
    """The verdict line of a run that judged itself invalid (docs/validity.md); None for a
    valid run, a sim run, or a metrics file whose section is not readable."""
    v = metrics.get("validity")
    try:
        return None if v is None or v["valid"] else verdict_line(v, len(metrics["robots"]))
    except (KeyError, TypeError, ValueError):
        return "run INVALID (its validity section is unreadable)"


def goal_failures(metrics: Mapping, events: Iterable[Mapping]) -> list[str]:
    """Why a run missed its goal, every follower settled and no robot lost (its agent's
    liveliness gone during the run); empty when it met it."""
    out = []
    unsettled = [
        rid for rid, m in metrics["robots"].items()
        if m["leader"] is not None and m["settle_time_s"] is None
    ]  # fmt: skip
    if unsettled:
        out.append(f"never settled: {', '.join(unsettled)}")
    lost = sorted({str(e["robot"]) for e in events if e["event"] == "robot_lost"})
    if lost:
        out.append(f"lost during the run: {', '.join(lost)}")
    return out


def summary_rows(metrics: Mapping) -> list[list[str]]:
    """One row per robot: its id, then one cell per :data:`COLUMNS` entry."""
    return [[rid] + [cell(m) for _, cell, _ in COLUMNS] for rid, m in metrics["robots"].items()]


def summary_table(metrics: Mapping) -> Table:
    t = Table(title=title(metrics))
    t.add_column("robot", justify="left")
    for header, _, left in COLUMNS:
        t.add_column(header, justify="left" if left else "right")
    for row in summary_rows(metrics):
        t.add_row(*row)
    t.caption = caption(metrics)
    return t


LINK_COLUMNS = tuple(c for c in LINK_COUNTERS if c != "dropped")  # its parts are shown


def links_table(links: Mapping[str, Mapping]) -> Table | None:
    """Per-link counters, when any link did more than delay its messages."""
    if not any(st[c] for st in links.values() for c in LINK_COLUMNS[2:]):
        return None
    t = Table(title="links")
    t.add_column("link")
    for col in (*LINK_COLUMNS, "delay mean/max s"):
        t.add_column(col.replace("dropped_", "drop ").replace("_", " "), justify="right")
    for name, st in links.items():
        d = st["delay_s"]
        t.add_row(
            name,
            *(str(st[c]) for c in LINK_COLUMNS),
            f"{_f(d['mean'], '{:.3f}')}/{_f(d['max'], '{:.3f}')}",
        )
    return t


def chaos_table(entries: Iterable[Mapping]) -> Table:
    """One row per injected fault: when, and how the formation recovered."""
    t = Table(title="chaos")
    for col in ("#", "fault", "target", "t s", "end s", "recovery s", "peak error m"):
        t.add_column(col, justify="left" if col in ("fault", "target") else "right")
    for e in entries:
        t.add_row(
            str(e["index"]),
            e["fault"],
            e["target"],
            _f(e["t_s"]),
            _f(e["end_s"]),
            "never" if e["recovery_s"] is None else _f(e["recovery_s"]),
            _f(e["peak_error_m"], "{:.3f}"),
        )
    return t
