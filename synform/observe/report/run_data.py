"""A run folder (``docs/run_folder.md``) read back and checked, as numpy columns.

Every problem is a :class:`RunFolderError` whose one-line message names the file and the
field, so ``synform report`` can print it and exit 2.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synform.scenario.fields import ScenarioError
from synform.scenario.loading import scenario_from_dict
from synform.scenario.schema import Scenario
from synform.sim_world.records import MEASURED_FIELDS, PLAN_FIELDS, TICK_FIELDS

TEXT_FIELDS = ("robot", "action", "status")
BOOL_FIELDS = ("syn_point",)
NUMBER_FIELDS = tuple(f for f in TICK_FIELDS if f not in TEXT_FIELDS + BOOL_FIELDS)


class RunFolderError(ValueError):
    """A run folder that cannot be reported on; the message is one line."""


@dataclass
class RobotSeries:
    """One robot's ticks: ``num`` holds every numeric TickRecord field (NaN where empty)."""

    num: dict[str, np.ndarray]
    action: list[str]
    status: list[str]
    syn_point: np.ndarray  # bool

    @property
    def t_s(self) -> np.ndarray:
        return self.num["t_true_s"]


@dataclass
class RunData:
    run_dir: Path
    scenario: Scenario
    metrics: dict
    ticks: dict[str, RobotSeries]
    world_t_s: np.ndarray
    poses: dict[str, np.ndarray]  # (n, 3): x, y, theta on the world grid
    formation_error_m: dict[str, np.ndarray]  # followers only
    events: list[dict]
    # robot -> plans/<robot>.csv's columns (PLAN_FIELDS); None: the folder has no plans/
    plans: dict[str, dict[str, np.ndarray]] | None = None

    @property
    def followers(self) -> list[str]:
        return [f for _, f in self.scenario.links]


def _json(path: Path) -> object:
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (not a run folder written by `synform sim --out`)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path}: not valid JSON ({exc})") from None


def _csv(path: Path, required: tuple[str, ...], allow_empty: bool = False) -> list[dict[str, str]]:
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (not a run folder written by `synform sim --out`)")
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [c for c in required if c not in header]
            if missing:
                raise RunFolderError(f"{path}: missing column {missing[0]!r}")
            rows = list(reader)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise RunFolderError(f"{path}: not a readable CSV ({exc})") from None
    if not rows and not allow_empty:
        raise RunFolderError(f"{path}: no rows")
    return rows


def _number(path: Path, line: int, col: str, raw: str | None) -> float:
    if raw is None:
        raise RunFolderError(f"{path} line {line}: column {col!r} is missing")
    if raw == "":
        return math.nan
    try:
        return float(raw)
    except ValueError:
        msg = f"{path} line {line}: column {col!r}: {raw!r} is not a number"
        raise RunFolderError(msg) from None


def _columns(
    path: Path, rows: list[dict[str, str]], cols: tuple[str, ...]
) -> dict[str, np.ndarray]:
    # line 1 is the header
    return {
        c: np.array([_number(path, i + 2, c, r.get(c)) for i, r in enumerate(rows)]) for c in cols
    }


def _robot_series(path: Path) -> RobotSeries:
    required = tuple(f for f in TICK_FIELDS if f not in MEASURED_FIELDS)
    rows = _csv(path, required, allow_empty=True)  # a robot that never ticked
    rows = [{**dict.fromkeys(MEASURED_FIELDS, ""), **r} for r in rows]  # older run folders
    num = _columns(path, rows, NUMBER_FIELDS)
    if not np.all(np.isfinite(num["t_true_s"])):
        raise RunFolderError(f"{path}: column 't_true_s' must be a finite number on every row")
    return RobotSeries(
        num=num,
        action=[r["action"] for r in rows],
        status=[r["status"] for r in rows],
        syn_point=np.array([r["syn_point"] == "True" for r in rows]),
    )


def _events(path: Path) -> list[dict]:
    if not path.is_file():
        return []  # a run without events (older folders, or none happened)
    out = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            ev = json.loads(line)
        except json.JSONDecodeError:
            raise RunFolderError(f"{path} line {i}: not valid JSON") from None
        t = ev.get("t_s") if isinstance(ev, dict) else None
        if not isinstance(t, int | float) or not math.isfinite(t):
            raise RunFolderError(f"{path} line {i}: field 't_s' must be a finite number")
        out.append(ev)
    return out


def _plan_row_problem(cols: dict[str, np.ndarray]) -> int | None:
    """The first row that is not ``k = 0`` (a new plan) nor the next row of the plan above
    it (``k`` + 1, same ``t_true_s`` and ``seq``); None if every row is one of those."""
    k, t, seq = cols["k"], cols["t_true_s"], cols["seq"]
    ok = k == 0
    ok[1:] |= (k[1:] == k[:-1] + 1) & (t[1:] == t[:-1]) & (seq[1:] == seq[:-1])
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else None


def _plans(run_dir: Path, robots: list[str]) -> dict[str, dict[str, np.ndarray]] | None:
    """``plans/<robot>.csv`` of every robot, or None for a folder without ``plans/`` (the
    distributed shell's, or an older one): every cell a finite number, each instant's
    rows ``k`` = 0, 1, 2, ... with one ``t_true_s`` and one ``seq``."""
    plans_dir = run_dir / "plans"
    if not plans_dir.is_dir():
        return None
    out = {}
    for rid in robots:
        path = plans_dir / f"{rid}.csv"
        cols = _columns(path, _csv(path, PLAN_FIELDS, allow_empty=True), PLAN_FIELDS)
        for c, col in cols.items():
            if not np.all(np.isfinite(col)):
                raise RunFolderError(f"{path}: column {c!r} must be a finite number on every row")
        bad = _plan_row_problem(cols)
        if bad is not None:
            raise RunFolderError(f"{path} line {bad + 2}: column 'k' does not continue its plan")
        out[rid] = cols
    return out


def load_run(run_dir: Path) -> RunData:
    """Read and check everything ``synform report`` draws."""
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder")
    raw_scn = _json(run_dir / "scenario.json")
    if not isinstance(raw_scn, dict):
        raise RunFolderError(f"{run_dir / 'scenario.json'}: expected a JSON object")
    try:
        scn = scenario_from_dict(raw_scn)
    except ScenarioError as exc:
        raise RunFolderError(f"{run_dir / 'scenario.json'}: {exc}") from None
    metrics = _json(run_dir / "metrics.json")
    if not isinstance(metrics, dict) or not isinstance(metrics.get("robots"), dict):
        raise RunFolderError(f"{run_dir / 'metrics.json'}: expected an object with 'robots'")
    for rid in scn.robots:
        if not isinstance(metrics["robots"].get(rid), dict):
            raise RunFolderError(f"{run_dir / 'metrics.json'}: robots.{rid}: missing")
    ticks = {rid: _robot_series(run_dir / "ticks" / f"{rid}.csv") for rid in scn.robots}
    followers = [f for _, f in scn.links]
    pose_cols = tuple(f"{r}_{c}" for r in scn.robots for c in ("x", "y", "theta"))
    err_cols = tuple(f"{f}_formation_error_m" for f in followers)
    world_path = run_dir / "world.csv"
    world_rows = _csv(world_path, ("t_s", *pose_cols, *err_cols))
    world = _columns(world_path, world_rows, ("t_s", *pose_cols, *err_cols))
    return RunData(
        run_dir=run_dir,
        scenario=scn,
        metrics=metrics,
        ticks=ticks,
        world_t_s=world["t_s"],
        poses={
            r: np.column_stack([world[f"{r}_{c}"] for c in ("x", "y", "theta")]) for r in scn.robots
        },
        formation_error_m={f: world[f"{f}_formation_error_m"] for f in followers},
        events=_events(run_dir / "events.jsonl"),
        plans=_plans(run_dir, list(scn.robots)),
    )
