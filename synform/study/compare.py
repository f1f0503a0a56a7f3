"""``synform study compare``: a study file's grid run, its results written, its tables."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rich.table import Table

from synform.study import results
from synform.study.runner import run_study, usable_cpus
from synform.study.spec import load_study

RESULTS = ("results.json", "results.md", "results.csv")


def run_compare(
    study_file: Path,
    out_dir: Path,
    jobs: int | None = None,
    resume: bool = False,
    figures: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Load and check the study, run its missing cells, write DIR's results (and figures
    with their index.html); return results.json's content."""
    study = load_study(study_file)  # every error before anything runs
    if figures:  # matplotlib (the report extra) missing: say so before the cells run
        from synform.study.figures import write_figures
    jobs = jobs or usable_cpus()
    out_dir.mkdir(parents=True, exist_ok=True)
    outcome = run_study(study, out_dir, jobs, resume, progress)
    res = results.build(study, outcome, jobs)
    results.write_json(out_dir / "results.json", res)
    results.write_md(out_dir / "results.md", res)
    results.write_csv(out_dir / "results.csv", res)
    if figures:
        write_figures(out_dir, res, outcome.records)
    return res


def compare_table(res: Mapping[str, Any]) -> list[Table]:
    """One table per comparison and scenario: each variant's mean [95 % CI] over seeds,
    and under it its paired difference from the baseline."""
    tables = []
    for comp in res["comparisons"]:
        for scn in comp["scenarios"]:
            n = len(comp["seeds"])
            t = Table(
                title=f"{comp['name']}: {scn}, {n} seeds, baseline {comp['baseline']}",
                caption="mean [95 % CI] over seeds; − baseline: paired difference [95 % CI], "
                "Wilcoxon p; .max/.mean: over followers",
            )
            head, rows = results.table(comp, scn)
            for i, h in enumerate(head):
                t.add_column(h, justify="right" if i else "left")
            for row in rows:
                t.add_row(*row)
            tables.append(t)
    return tables
