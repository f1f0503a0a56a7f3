"""A study's results: ``results.json`` (every cell, per-variant aggregates, the paired
comparison with the baseline), ``results.md`` (the table a paper would print) and
``results.csv`` (one row per cell).

``results.json`` depends only on the study and the cells' numbers: cells in study order,
whatever order they completed in; wall times sit in its one ``timing`` section.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from synform import __version__
from synform.study.cells import scenario_hash
from synform.study.runner import RunOutcome
from synform.study.spec import Cell, Comparison, Study
from synform.study.stats import paired, summary
from synform.study.values import columns, per_follower


def _column_names(comp: Comparison, recs: list[Mapping[str, Any]]) -> list[str]:
    """From the comparison's first successful cell (every metric read strictly)."""
    for rec in recs:
        if rec["status"] == "ok":
            return [c for m in comp.metrics for c in columns(rec["metrics"], m)]
    return list(comp.metrics)


def _cell_row(comp: Comparison, cell: Cell, rec: Mapping[str, Any], cols: list[str]) -> dict:
    row: dict[str, Any] = {
        "scenario": cell.scenario,
        "variant": cell.variant,
        "seed": cell.seed,
        "key": rec["key"],
        "status": rec["status"],
    }
    if rec["status"] == "ok":
        m = rec["metrics"]
        vals: dict[str, Any] = {}
        for name in comp.metrics:
            vals.update(columns(m, name, strict=False))
        row["values"] = {c: vals.get(c) for c in cols}
        per = {name: per_follower(m, name) for name in comp.metrics}
        row["followers"] = {k: v for k, v in per.items() if v is not None}
    else:
        row["values"] = dict.fromkeys(cols)
        row["error"] = rec["error"]
    row["replay"] = cell.replay
    return row


def _comparison(comp: Comparison, out: RunOutcome) -> dict[str, Any]:
    recs = [out.records[out.keys[id(c)]] for c in comp.cells]
    cols = _column_names(comp, recs)
    rows = [_cell_row(comp, c, r, cols) for c, r in zip(comp.cells, recs, strict=True)]
    variants = [v.name for v in comp.variants]
    # (scenario, variant) -> seed -> column -> value
    by: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for row in rows:
        by.setdefault((row["scenario"], row["variant"]), {})[row["seed"]] = row["values"]
    aggregates: dict[str, dict[str, dict[str, Any]]] = {}
    comparisons: dict[str, dict[str, dict[str, Any]]] = {}
    for scn in comp.scenarios:
        aggregates[scn] = {}
        for v in variants:
            cells = by[(scn, v)]
            agg = {}
            for col in cols:
                vals = [cells[s][col] for s in comp.seeds if cells[s][col] is not None]
                agg[col] = {**summary(vals), "missing": len(comp.seeds) - len(vals)}
            aggregates[scn][v] = agg
        base = by[(scn, comp.baseline)]
        comparisons[scn] = {}
        for v in variants:
            if v == comp.baseline:
                continue
            cells = by[(scn, v)]
            diff = {}
            for col in cols:
                seeds = [
                    s for s in comp.seeds if cells[s][col] is not None and base[s][col] is not None
                ]
                diff[col] = {
                    **paired([cells[s][col] for s in seeds], [base[s][col] for s in seeds]),
                    "seeds": seeds,
                }
            comparisons[scn][v] = diff
    hashes: dict[str, dict[str, str]] = {}  # scenario -> variant -> the resolved scenario's
    for c in comp.cells:
        if c.variant not in hashes.setdefault(c.scenario, {}):
            hashes[c.scenario][c.variant] = scenario_hash(c.scn)
    return {
        "name": comp.name,
        "description": comp.description,
        "baseline": comp.baseline,
        "scenarios": list(comp.scenarios),
        "variants": [
            {"name": v.name, "description": v.description, "set": list(v.set)}
            for v in comp.variants
        ],
        "seeds": list(comp.seeds),
        "duration_s": {c.scenario: c.duration_s for c in comp.cells},
        "metrics": list(comp.metrics),
        "columns": cols,
        "scenario_hashes": hashes,
        "failed": sum(r["status"] != "ok" for r in rows),
        "aggregates": aggregates,
        "paired": comparisons,
        "cells": rows,
    }


def build(study: Study, out: RunOutcome, jobs: int) -> dict[str, Any]:
    cell_wall = sum(r.get("wall_s", 0.0) for r in out.records.values())
    simulated = sum(c.duration_s for c in study.cells)
    return {
        "study": study.name,
        "description": study.description,
        "synform": __version__,
        "comparisons": [_comparison(comp, out) for comp in study.comparisons],
        "timing": {
            "wall_s": out.wall_s,
            "jobs": jobs,
            "cells": len(out.records),
            "cells_run": out.ran,
            "cells_reused": out.reused,
            "cell_wall_s_sum": cell_wall,
            "simulated_s": simulated,
        },
    }


# -- text ----------------------------------------------------------------------------------


def fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def mean_ci(agg: Mapping[str, Any]) -> str:
    if agg["n"] == 0:
        return f"- ({agg['missing']} none)"
    ci = agg["ci95"]
    text = fmt(agg["mean"]) if ci is None else f"{fmt(agg['mean'])} [{fmt(ci[0])}, {fmt(ci[1])}]"
    return text + (f" ({agg['missing']} none)" if agg["missing"] else "")


def diff_ci(d: Mapping[str, Any]) -> str:
    if d["n"] == 0:
        return "-"
    ci = d["ci95"]
    text = f"{d['mean']:+.3g}" + ("" if ci is None else f" [{ci[0]:+.3g}, {ci[1]:+.3g}]")
    p = d["wilcoxon_p"]
    return text + (" p=-" if p is None else f" p={p:.2g}")


def table(comp: Mapping[str, Any], scenario: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows, one row per metric column: each variant's mean [95 % CI] over seeds,
    then each other variant's difference from the baseline (the mean [95 % CI] of the
    paired differences, Wilcoxon p)."""
    names = [v["name"] for v in comp["variants"]]
    others = [v for v in names if v != comp["baseline"]]
    head = ["metric", *names, *(f"{v} − {comp['baseline']}" for v in others)]
    agg, diff = comp["aggregates"][scenario], comp["paired"][scenario]
    rows = [
        [col, *(mean_ci(agg[v][col]) for v in names), *(diff_ci(diff[v][col]) for v in others)]
        for col in comp["columns"]
    ]
    return head, rows


def write_md(path: Path, res: Mapping[str, Any]) -> None:
    lines = [f"# Study {res['study']}", ""]
    if res["description"]:
        lines += [res["description"], ""]
    lines += [
        "Each variant: the mean over seeds [95 % t-interval]; `− baseline`: the mean "
        "paired difference over the same seeds [95 % t-interval], Wilcoxon signed-rank p. "
        "`.max`/`.mean`: over the followers. `(k none)`: seeds without a value.",
        "",
    ]
    for comp in res["comparisons"]:
        lines += [f"## {comp['name']}", ""]
        if comp["description"]:
            lines += [comp["description"], ""]
        seeds = comp["seeds"]
        lines += [f"{len(seeds)} seeds ({seeds[0]}..{seeds[-1]}), baseline {comp['baseline']}.", ""]
        for scn in comp["scenarios"]:
            lines += [f"### {scn} ({comp['duration_s'][scn]:g} s)", ""]
            head, rows = table(comp, scn)
            lines.append("| " + " | ".join(head) + " |")
            lines.append("| --- " * len(head) + "|")
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            lines.append("")
        failed = [c for c in comp["cells"] if c["status"] != "ok"]
        if failed:
            lines += ["Failed cells:", ""]
            lines += [f"- {c['scenario']} {c['variant']} seed {c['seed']}: {c['error']}; "
                      f"replay: `{c['replay']}`" for c in failed]  # fmt: skip
            lines.append("")
    path.write_text("\n".join(lines))


def write_csv(path: Path, res: Mapping[str, Any]) -> None:
    cols: list[str] = []
    for comp in res["comparisons"]:
        cols += [c for c in comp["columns"] if c not in cols]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["comparison", "scenario", "variant", "seed", "status", *cols, "error", "key"])
        for comp in res["comparisons"]:
            for c in comp["cells"]:
                vals = ["" if c["values"].get(k) is None else repr(c["values"][k]) for k in cols]
                w.writerow([comp["name"], c["scenario"], c["variant"], c["seed"], c["status"],
                            *vals, c.get("error") or "", c["key"]])  # fmt: skip


def write_json(path: Path, res: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(res, indent=2) + "\n")
