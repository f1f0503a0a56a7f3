"""``synform explore``: seeded random fault schedules in virtual time, checked against the
invariants (docs/reliability.md, "Explore")."""

from __future__ import annotations

import os
import shlex
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import click
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from synform.cli.common import (
    config_errors,
    console,
    err_console,
    file_option,
    load,
    set_option,
)
from synform.observe.run_folder import write_json
from synform.scenario.schema import Scenario
from synform.sim.explore import (
    RunReport,
    explore_run,
    replay_command,
    resettle_threshold_m,
    summary,
)


@click.command("explore")
@click.argument("scenario", required=False, default="default")
@click.option("--runs", type=click.IntRange(min=1), default=20, help="Runs to make.")
@click.option("--seed", type=click.IntRange(min=0), default=0, help="Run i uses seed SEED + i.")
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Runs simulated in parallel processes (default: one per usable CPU, at most RUNS).",
)
@set_option
@file_option(
    "--json",
    "json_path",
    "Write the summary (runs, violations with their replay command, throughput) here.",
)
@config_errors
def explore(
    scenario: str,
    runs: int,
    seed: int,
    jobs: int | None,
    overrides: tuple[str, ...],
    json_path: Path | None,
) -> None:
    """Draw a random fault schedule per run from its seed, simulate SCENARIO under it and
    check the invariants; exit 1 if any was violated."""
    scn = load(scenario, overrides)
    # What the replay command names: the scenario and its overrides.
    scenario = " ".join([scenario, *(f"--set {shlex.quote(o)}" for o in overrides)])
    seeds = range(seed, seed + runs)
    jobs = min(runs, jobs or _usable_cpus())
    t0 = time.perf_counter()
    reports: list[RunReport] = []
    with Progress(
        TextColumn("[bold]explore[/] run"),
        MofNCompleteColumn(),
        BarColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
    ) as bar:
        task = bar.add_task("runs", total=runs)
        for rep in _runs(scn, seeds, jobs):
            reports.append(rep)
            bar.advance(task)
            _print_violations(scenario, rep)
            if json_path is not None:  # so far: an interrupted exploration keeps its runs
                write_json(json_path, _summary(scenario, scn, reports, t0))
    out = _summary(scenario, scn, reports, t0)
    console.print(_table(out))
    if json_path is not None:
        write_json(json_path, out)
    sys.exit(1 if out["violations"] else 0)


def _summary(scenario: str, scn: Scenario, reports: list[RunReport], t0: float) -> dict:
    wall_s = time.perf_counter() - t0
    return summary(scenario, reports, wall_s, threshold_m=resettle_threshold_m(scn))


def _print_violations(scenario: str, rep: RunReport) -> None:
    for v in rep.violations:
        err_console.print(
            f"seed {rep.seed}: {v.invariant} violated"
            f"{'' if v.robot is None else f' by {v.robot}'}"
            f"{'' if v.t_s is None else f' at {v.t_s:.2f} s'}: {v.detail}\n"
            f"  replay: {replay_command(scenario, rep.seed)}",
            highlight=False,
            markup=False,
        )


def _usable_cpus() -> int:
    """CPUs this process may run on (its affinity, where the platform has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _runs(scn: Scenario, seeds: range, jobs: int) -> Iterator[RunReport]:
    """Each seed's run, in seed order; ``jobs`` > 1 spreads them over processes."""
    if jobs == 1:
        yield from map(explore_run, [scn] * len(seeds), seeds)
        return
    with ProcessPoolExecutor(jobs) as pool:
        yield from pool.map(explore_run, [scn] * len(seeds), seeds)


def _table(out: dict) -> Table:
    t = Table(title=f"explore {out['scenario']}: {out['runs']} runs", show_header=False)
    drawn = ", ".join(f"{k} {n}" for k, n in out["faults_drawn"].items())
    rows = [
        ("faults drawn", f"{out['faults']} ({drawn})"),
        ("invariants", ", ".join(out["invariants"])),
        ("violations", str(len(out["violations"]))),
        ("worst recovery", _s(out["worst_recovery_s"])),
        (
            "worst re-settle",
            f"{_s(out['worst_resettle_s'])} (bound {out['resettle_bound_s']:g} s, "
            f"under {out['resettle_threshold_m']:g} m)",
        ),
        ("simulated / wall", f"{out['simulated_s']:.0f} s / {out['wall_s']:.0f} s"),
        ("throughput", f"{out['sim_per_wall']:.1f} simulated s per wall-clock s"),
    ]
    for k, v in rows:
        t.add_row(k, v)
    return t


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f} s"
