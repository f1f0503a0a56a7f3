"""``synform bench capacity``: the largest fleet this machine runs validly in real time.

A bounded search over N with :func:`synform.tools.bench.scale.run` (a generated tree
through ``synform up``): the first N is the estimate from the measured per-robot costs
(``synform.runtime.capacity``), then bisection between the largest N whose run was valid
(docs/validity.md) and the smallest whose run was not, a few short runs in all; then a
longer confirming run at the best N. If that one is invalid, a second one runs
``CONFIRM_STEP`` (85 %) of that N. ``max_robots`` is the confirmed N (None if
even the smallest was invalid), with the per-robot CPU of agents, world and emulator
measured in the confirming run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from synform.runtime.capacity import (
    AGENT_PCT,
    EMULATOR_PCT,
    MEASURED_HZ,
    USABLE_SHARE,
    WORLD_PCT,
    cores_needed,
    usable_cores,
)
from synform.tools.bench import scale

TEMPLATES = ("tree",)  # generated formations the search can run (synform.tools.formation_gen)
MAX_CONFIRMS = 2
CONFIRM_STEP = 0.85  # a confirming run that failed: the next one tries this share of its N

Runner = Callable[..., dict]


def estimate(period_s: float, cores: int) -> int:
    """The N the measured costs say fills ``USABLE_SHARE`` of ``cores``."""
    per_robot = (AGENT_PCT + WORLD_PCT + EMULATOR_PCT) / 100.0 / (period_s * MEASURED_HZ)
    return max(1, math.floor(USABLE_SHARE * cores / per_robot))


def _brief(r: dict) -> dict:
    usage = r.get("usage") or {}
    return {
        "agents": r["agents"],
        "duration_s": r["duration_s"],
        "valid": bool(r["valid"]),
        "verdict": r["verdict"],
        "machine_cpu_pct": usage.get("machine_cpu_pct"),
    }


def search(
    lo: int,
    hi: int,
    period_s: float = 0.1,
    duration_s: float = 20.0,
    confirm_s: float = 40.0,
    max_runs: int = 5,
    template: str = "tree",
    progress: Callable[[str], None] | None = None,
    runner: Runner = scale.run,
) -> dict[str, Any]:
    """The largest N in ``[lo, hi]`` run validly, within ``max_runs`` short runs and at
    most ``MAX_CONFIRMS`` confirming ones."""
    if template not in TEMPLATES:
        raise ValueError(f"template: {template!r} is not one of {', '.join(TEMPLATES)}")
    if not 1 <= lo <= hi:
        raise ValueError(f"bounds: expected 1 <= min <= max, got {lo} and {hi}")
    say = progress or (lambda _: None)
    cores = usable_cores()
    good, bad = lo - 1, hi + 1  # largest known valid, smallest known invalid
    n = min(hi, max(lo, estimate(period_s, cores)))
    runs: list[dict] = []
    confirmed: dict | None = None
    short = confirms = 0
    while True:
        if good + 1 < bad and short < max_runs:
            say(f"N = {n}: {duration_s:g} s ({short + 1} of at most {max_runs})")
            r = runner(n, duration_s, progress=say, period_s=period_s)
            short += 1
            runs.append(_brief(r))
            good, bad = (n, bad) if r["valid"] else (good, n)
            n = (good + bad) // 2 if bad <= hi else min(hi, max(n + 1, 2 * good))
            continue
        if good < lo or confirms >= MAX_CONFIRMS:
            break
        say(f"N = {good}: confirming, {confirm_s:g} s")
        r = runner(good, confirm_s, progress=say, period_s=period_s)
        confirms += 1
        runs.append(_brief(r))
        if r["valid"]:
            confirmed = r
            break
        # Not confirmed: the short runs were optimistic; confirm CONFIRM_STEP lower.
        bad = good
        good = math.floor(CONFIRM_STEP * bad) if math.floor(CONFIRM_STEP * bad) >= lo else lo - 1
        short = max_runs  # straight to the next confirmation
    usage = (confirmed or {}).get("usage") or {}
    return {
        "template": template,
        "period_s": period_s,
        "usable_cores": cores,
        "bounds": [lo, hi],
        "estimate": estimate(period_s, cores),
        "max_robots": None if confirmed is None else confirmed["agents"],
        "cores_needed_estimated": None
        if confirmed is None
        else cores_needed(confirmed["agents"], period_s),
        "agent_cpu_pct": (usage.get("agent_cpu_pct") or {}).get("median"),
        "agent_tick_cpu_ms": (usage.get("agent_tick_cpu_ms") or {}).get("median"),
        "world_cpu_pct_per_robot": usage.get("world_cpu_pct_per_robot"),
        "emulator_cpu_pct_per_robot": usage.get("emulator_cpu_pct_per_robot"),
        "machine_cpu_pct": usage.get("machine_cpu_pct"),
        "confirming_run": None if confirmed is None else confirmed["verdict"],
        "runs": runs,
    }
