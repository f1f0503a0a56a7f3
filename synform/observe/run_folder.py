"""The run folder both shells write and ``synform report`` reads (``docs/run_folder.md``).

RUN_DIR/metrics.json         the metrics contract (docs/metrics.md)
RUN_DIR/scenario.json        the validated scenario, every default filled in
RUN_DIR/ticks/<robot>.csv    one row per sampling instant (sim_world.records.TickRecord)
RUN_DIR/world.csv            ground truth every period: t_s, <id>_x, <id>_y, <id>_theta,
                             <follower>_formation_error_m
RUN_DIR/plans/<robot>.csv    sim only: every trajectory the robot published, one row per
                             trajectory row (sim_world.records.PublishedPlan)
RUN_DIR/events.jsonl         syn points, faults, process events (one JSON object a line)
RUN_DIR/checkpoint.bin, .log the world's checkpoint while a run of ``synform world`` /
                             ``up`` goes on (``synform.observe.checkpoint_file``), gone at its end
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import astuple
from pathlib import Path

from synform.scenario.schema import Scenario
from synform.sim_world.records import (
    PLAN_FIELDS,
    TICK_FIELDS,
    PublishedPlan,
    TickRecord,
    WorldSamples,
)

CHECKPOINT = "checkpoint.bin"


def write_json(path: Path, obj: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def _cell(v: object) -> object:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(float(v))  # a numpy float's repr is "np.float64(...)"
    return v


def write_run(
    out_dir: Path,
    scenario: Scenario,
    metrics: Mapping,
    ticks: Mapping[str, Sequence[TickRecord]],
    samples: WorldSamples,
    events: Iterable[Mapping],
    plans: Mapping[str, Sequence[PublishedPlan]] | None = None,
) -> None:
    """Write the run folder; ``plans`` (the sim's, if kept) makes ``plans/``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "metrics.json", metrics)
    write_json(out_dir / "scenario.json", scenario.model_dump(mode="json"))
    (out_dir / "ticks").mkdir(exist_ok=True)
    for rid, rows in ticks.items():
        with (out_dir / "ticks" / f"{rid}.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TICK_FIELDS)
            for row in rows:
                w.writerow([_cell(v) for v in astuple(row)])
    robots = list(samples.poses)
    followers = list(samples.formation_error_m)
    with (out_dir / "world.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["t_s"]
            + [f"{r}_{c}" for r in robots for c in ("x", "y", "theta")]
            + [f"{f}_formation_error_m" for f in followers]
        )
        for k, t in enumerate(samples.t_s):
            row: list[object] = [repr(t)]
            for r in robots:
                row.extend(repr(c) for c in samples.poses[r][k])
            row.extend(repr(samples.formation_error_m[f][k]) for f in followers)
            w.writerow(row)
    if plans is not None:
        _write_plans(out_dir / "plans", plans)
    with (out_dir / "events.jsonl").open("w") as fh:
        for ev in events:
            fh.write(json.dumps(ev) + "\n")


def _write_plans(plans_dir: Path, plans: Mapping[str, Sequence[PublishedPlan]]) -> None:
    plans_dir.mkdir(exist_ok=True)
    for rid, published in plans.items():
        with (plans_dir / f"{rid}.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(PLAN_FIELDS)
            for p in published:
                w.writerows([_cell(v) for v in row] for row in p.rows())


def read_ticks(run_dir: Path, robot: str) -> list[dict[str, str]]:
    with (run_dir / "ticks" / f"{robot}.csv").open() as fh:
        return list(csv.DictReader(fh))


def read_world(run_dir: Path) -> dict[str, list[float]]:
    """Columns of ``world.csv`` as float lists."""
    with (run_dir / "world.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else []
    return {c: [float(r[c]) for r in rows] for c in cols}
