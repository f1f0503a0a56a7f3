"""The MPC's judged outcomes reach the live table and the summary (docs/control.md,
"Converged or safe"): unconverged instants, fallbacks and brakes per robot."""

from __future__ import annotations

from synform import wire
from synform.messages import Telemetry
from synform.observe.live_status import LiveStatus
from synform.observe.summary import solver_outcomes, summary_table


def _report(counters: dict[str, int]) -> bytes:
    return wire.encode_telemetry(Telemetry(
        robot="f1", epoch=1, step=3, pid=1, t_local_s=0.3, action="control", status="fresh",
        error=(0.1, 0.0, 0.0), command=(0.5, 0.0), seq_used=2, ahead_steps=1.0, idx=0,
        syn_point=False, solve_ms=0.2, jitter_ms=0.1, pose_rtt_ms=None, tick_ms=1.0,
        deadline_misses=0, skipped_ticks=0, counters=counters, cpu_s=0.0, rss_mb=0.0,
    ))  # fmt: skip


def _cells(table, header: str) -> list[str]:
    col = next(c for c in table.columns if c.header == header)
    return [str(c) for c in col._cells]


def test_outcomes_read_zero_for_counters_not_yet_reported() -> None:
    assert solver_outcomes({}) == "0/0/0"
    outcomes = {"solver_unconverged": 5, "solver_fallbacks": 3, "solver_brakes": 2}
    assert solver_outcomes(outcomes) == "5/3/2"


def test_the_live_table_shows_each_robots_outcomes() -> None:
    status = LiveStatus(["leader", "f1"], 0.1)
    status.on_telemetry("", _report({"solver_unconverged": 4, "solver_fallbacks": 3,
                                      "solver_brakes": 1}))  # fmt: skip
    assert _cells(status.table("t"), "unconv/fb/brake") == ["-", "4/3/1"]


def test_the_summary_shows_the_runs_outcomes() -> None:
    from synform.api import simulate

    metrics = simulate("paper_4_1_line", duration_s=2.0)
    cells = _cells(summary_table(metrics), "unconv/fb/brake")
    want = [solver_outcomes(r["counters"]) for r in metrics["robots"].values()]
    assert cells == want and len(cells) == len(metrics["robots"])
