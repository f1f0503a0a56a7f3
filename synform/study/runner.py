"""Running a study's cells: resume, parallel processes, a record per cell as it completes.

Cells that share a key (the same resolved scenario and seed in two comparisons) run once.
Completion order does not matter: every result is read back by key.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synform.study.cells import CellStore, cell_key, run_cell
from synform.study.spec import Cell, Study
from synform.study.values import check_metrics


@dataclass
class RunOutcome:
    records: dict[str, dict[str, Any]]  # cell key -> record
    keys: dict[int, str]  # id(cell) -> key, for every cell of the study
    ran: int
    reused: int
    wall_s: float


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity, where the platform has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _series_cells(study: Study) -> set[int]:
    """The cells whose formation error is kept: each variant's first seed, per scenario."""
    if not study.series:
        return set()
    return {id(c) for comp in study.comparisons for c in comp.cells if c.seed == comp.seeds[0]}


def run_study(
    study: Study,
    out_dir: Path,
    jobs: int,
    resume: bool,
    progress: Callable[[int, int], None] | None = None,
) -> RunOutcome:
    """Run every cell not already recorded (with ``resume``), ``jobs`` at a time; each
    record is written as its cell completes. ``progress(done, total)`` after each."""
    t0 = time.perf_counter()
    store = CellStore(out_dir)
    series = _series_cells(study)
    keys: dict[int, str] = {}
    todo: dict[str, tuple[Cell, bool]] = {}
    for c in study.cells:
        key = keys[id(c)] = cell_key(c)
        want = id(c) in series or (key in todo and todo[key][1])
        todo[key] = (c, want)
    records: dict[str, dict[str, Any]] = {}
    if resume:
        for key, (_, want) in list(todo.items()):
            rec = store.read(key)
            if rec is not None and rec.get("status") == "ok" and (not want or "series" in rec):
                records[key] = rec
                del todo[key]
    reused = len(records)
    total = reused + len(todo)
    if progress is not None:
        progress(reused, total)

    unchecked = {comp.name: comp for comp in study.comparisons}
    comps_of: dict[str, list[str]] = {}
    for comp in study.comparisons:
        for c in comp.cells:
            comps_of.setdefault(keys[id(c)], []).append(comp.name)

    def done(key: str, rec: dict[str, Any]) -> None:
        c = todo[key][0]
        rec = {"key": key, "replay": c.replay, **rec}
        if rec["status"] == "ok":  # a metric no run has: stop now, not at the end
            for name in comps_of[key]:
                if name in unchecked:
                    check_metrics(unchecked.pop(name).metrics, rec["metrics"])
        store.write(key, rec)
        records[key] = rec
        if progress is not None:
            progress(len(records), total)

    items = list(todo.items())
    if jobs <= 1 or len(items) <= 1 or study.shell == "up":  # real-time runs: one at a time
        for key, (c, want) in items:
            done(key, run_cell(c, want))
    else:
        _pool(items, jobs, done)
    return RunOutcome(records, keys, len(items), reused, time.perf_counter() - t0)


def _pool(
    items: list[tuple[str, tuple[Cell, bool]]],
    jobs: int,
    done: Callable[[str, dict[str, Any]], None],
) -> None:
    """At most ``jobs`` cells in flight (so an interrupted study has queued nothing more)."""
    pending = iter(items)
    with ProcessPoolExecutor(min(jobs, len(items))) as pool:
        running: dict[Future, str] = {}

        def submit() -> None:
            for key, (c, want) in pending:
                running[pool.submit(run_cell, c, want)] = key
                return

        try:
            for _ in range(jobs):
                submit()
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    done(running.pop(fut), fut.result())
                    submit()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
