"""A cell's numbers: a study's metrics read from a metrics JSON (docs/metrics.md).

A metric is a top-level key (``formation_settle_time_s``), a dotted path
(``links.leader->f1.delay_s.mean``, ``robots.f1.settle_time_s``), or a per-robot key
(``settle_time_s``), read for every follower and reduced to two columns, ``<key>.max``
and ``<key>.mean``; a follower without a value (null: never settled, say) leaves both
null for that cell, since neither the worst nor the mean follower is then known.
Booleans count as 0/1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from synform.study.spec import StudyError

REDUCTIONS = ("max", "mean")


def _lookup(metrics: Mapping[str, Any], path: str) -> tuple[bool, Any]:
    node: Any = metrics
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def followers(metrics: Mapping[str, Any]) -> list[str]:
    return [rid for rid, r in metrics["robots"].items() if r.get("leader") is not None]


def is_per_robot(metrics: Mapping[str, Any], metric: str) -> bool:
    if _lookup(metrics, metric)[0]:
        return False
    return any(metric in metrics["robots"][f] for f in followers(metrics))


def _number(metric: str, v: Any) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(v):
        return float(v)
    raise StudyError(f"metrics: {metric} is not a number in the metrics JSON ({v!r})")


def columns(metrics: Mapping[str, Any], metric: str, strict: bool = True) -> dict[str, Any]:
    """The column(s) ``metric`` gives for one run. A metric the run lacks is an error when
    ``strict``, else its columns are null (a conditional key, ``[when …]`` in the docs)."""
    found, v = _lookup(metrics, metric)
    if found:
        return {metric: _number(metric, v)}
    fs = followers(metrics)
    if fs and any(metric in metrics["robots"][f] for f in fs):
        vals = [_number(metric, metrics["robots"][f].get(metric)) for f in fs]
        known = [x for x in vals if x is not None]
        if len(known) < len(vals):
            return {f"{metric}.{r}": None for r in REDUCTIONS}
        return {f"{metric}.max": max(known), f"{metric}.mean": math.fsum(known) / len(known)}
    if not strict:
        return {}
    raise StudyError(
        f"metrics: {metric} is neither a path of the metrics JSON nor a key of its "
        "followers' robots.<id> (docs/metrics.md)"
    )


def per_follower(metrics: Mapping[str, Any], metric: str) -> dict[str, float | None] | None:
    """Each follower's own value of a per-robot metric (None for other metrics)."""
    if not is_per_robot(metrics, metric):
        return None
    return {f: _number(metric, metrics["robots"][f].get(metric)) for f in followers(metrics)}


def check_metrics(names: tuple[str, ...], metrics: Mapping[str, Any]) -> None:
    """Every metric named is readable from a run's metrics JSON (checked on a comparison's
    first cell to complete, so a misspelt metric stops the study at once)."""
    for m in names:
        columns(metrics, m)
