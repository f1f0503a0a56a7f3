"""A study's cells: their key, one cell's run in the sim shell, and the folder of cell files.

A cell is keyed by the SHA-256 of what decides its numbers: the synform version, the
resolved scenario (every default filled in, the variant applied), the seed, the duration
and the chaos plan. Its record, ``DIR/cells/<key>.json``, holds the whole metrics JSON
(docs/metrics.md) or the error it raised, its replay command and its wall time; it is
written whole (a temporary file renamed), so a run killed at any moment leaves only
complete records, and ``--resume`` reruns exactly the cells without one.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import traceback
from pathlib import Path
from typing import Any

from synform import __version__
from synform.scenario.chaos_plan import ChaosPlan
from synform.scenario.schema import Scenario
from synform.sim.simulator import simulate
from synform.study.spec import Cell

CELLS = "cells"


def cell_key(cell: Cell) -> str:
    ident = {
        "synform": __version__,
        "scenario": cell.scn.model_dump(mode="json"),
        "seed": cell.seed,
        "duration_s": cell.duration_s,
        "chaos": None if cell.chaos is None else cell.chaos.model_dump(mode="json"),
    }
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:20]


def scenario_hash(scn: Scenario) -> str:
    """The resolved scenario's own hash (recorded in results.json)."""
    text = json.dumps(scn.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def run_cell(
    scn: Scenario, seed: int, duration_s: float, plan: ChaosPlan | None, series: bool
) -> dict[str, Any]:
    """Simulate one cell; an exception becomes a failed record (the study goes on)."""
    t0 = time.perf_counter()
    try:
        res = simulate(scn, seed=seed, duration_s=duration_s, plan=plan)
        rec: dict[str, Any] = {"status": "ok", "error": None, "metrics": res.metrics}
        if series:
            s = res.samples
            rec["series"] = {"t_s": s.t_s, "formation_error_m": s.formation_error_m}
    except Exception as exc:
        frames = traceback.extract_tb(exc.__traceback__)[-1:]
        where = "".join(f" at {Path(f.filename).name}:{f.lineno}" for f in frames)
        rec = {"status": "failed", "error": f"{type(exc).__name__}: {exc}{where}", "metrics": None}
    rec["wall_s"] = time.perf_counter() - t0
    return rec


class CellStore:
    """``DIR/cells``: one JSON record per cell key."""

    def __init__(self, out_dir: Path) -> None:
        self.dir = out_dir / CELLS
        self.dir.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def read(self, key: str) -> dict[str, Any] | None:
        """The record, or None if there is none (or it is unreadable: rerun it)."""
        try:
            return json.loads(self.path(key).read_text())
        except (OSError, ValueError):
            return None

    def write(self, key: str, record: dict[str, Any]) -> None:
        tmp = self.dir / f".{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(record) + "\n")
        tmp.replace(self.path(key))
