"""A study's cells: their key, one cell's run in the sim shell, and the folder of cell files.

A cell is keyed by the SHA-256 of what decides its numbers: the synform version, the
shell, the resolved scenario (every default filled in, the variant applied), the seed, the duration
and the chaos plan. Its record, ``DIR/cells/<key>.json``, holds the whole metrics JSON
(docs/metrics.md) or the error it raised, its replay command and its wall time; it is
written whole (a temporary file renamed), so a run killed at any moment leaves only
complete records, and ``--resume`` reruns exactly the cells without one.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from synform import __version__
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
    if cell.shell != "sim":  # sim, the default, is left out of the key
        ident["shell"] = cell.shell
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:20]


def scenario_hash(scn: Scenario) -> str:
    """The resolved scenario's own hash (recorded in results.json)."""
    text = json.dumps(scn.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def run_cell(cell: Cell, series: bool) -> dict[str, Any]:
    """Run one cell; an exception (or a failed ``up``) becomes a failed record, and the
    study goes on."""
    t0 = time.perf_counter()
    rec = _up(cell) if cell.shell == "up" else _sim(cell, series)
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def _sim(cell: Cell, series: bool) -> dict[str, Any]:
    try:
        res = simulate(cell.scn, seed=cell.seed, duration_s=cell.duration_s, plan=cell.chaos)
    except Exception as exc:
        frames = traceback.extract_tb(exc.__traceback__)[-1:]
        where = "".join(f" at {Path(f.filename).name}:{f.lineno}" for f in frames)
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}{where}", "metrics": None}
    rec: dict[str, Any] = {"status": "ok", "error": None, "metrics": res.metrics}
    if series:
        s = res.samples
        rec["series"] = {"t_s": s.t_s, "formation_error_m": s.formation_error_m}
    return rec


def _up(cell: Cell) -> dict[str, Any]:
    """``synform up`` of the cell, in real time, its metrics JSON read back (no series:
    the run folder's ground truth is not kept)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "metrics.json"
        cmd = [sys.executable, "-m", "synform", *cell.args, "--quiet", "--json", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0 or not out.exists():
            lines = (proc.stderr or proc.stdout).strip().splitlines() or ["no output"]
            error = f"synform up exited {proc.returncode}: {lines[-1]}"
            return {"status": "failed", "error": error, "metrics": None}
        return {"status": "ok", "error": None, "metrics": json.loads(out.read_text())}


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
