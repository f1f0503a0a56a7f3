"""``synform study robustness``: one scenario key swept over values and seeds, in virtual time.

Each point of the grid is one sim run of the scenario with the variant's ``--set`` group, the
sweep's own ``--set KEY=VALUE`` and a seed; per variant and value the runs are reduced to
whether every follower settled in every seed, and the worst settle time, steady RMS, error
after settling, collisions and solver counters over the seeds (``sim_world.metrics``'s
figures, docs/metrics.md). Runs are independent, so they may go to separate processes; the
compiled solvers they need are built first, once each, in this process.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from synform import assembly
from synform.assembly.solver_cache import mpc_solver
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.scenario.schema import Scenario
from synform.sim.simulator import simulate

SOLVER_COUNTERS = ("solver_unconverged", "solver_fallbacks", "solver_brakes", "solver_failures")


@dataclass(frozen=True)
class Point:
    variant: str
    value: str
    seed: int
    sets: tuple[str, ...]  # every --set of this run, in order


def parse_variant(text: str) -> tuple[str, tuple[str, ...]]:
    """``NAME=SET[,SET...]`` (each SET a ``KEY=VALUE``) to ``(NAME, SETs)``; a SET may hold
    commas inside brackets or quotes (``q=[1,2,3]``)."""
    name, sep, rest = text.partition("=")
    if not sep or not name or not rest:
        raise ValueError(f"--variant {text!r}: expected NAME=KEY=VALUE[,KEY=VALUE...]")
    sets = tuple(split_top_level(rest))
    if any("=" not in s for s in sets):
        raise ValueError(f"--variant {text!r}: each set must be KEY=VALUE")
    return name, sets


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and quotes."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur))
    return [s.strip() for s in out if s.strip()]


def grid(
    key: str,
    values: Sequence[str],
    seeds: Iterable[int],
    base: Sequence[str] = (),
    variants: Mapping[str, Sequence[str]] | None = None,
) -> list[Point]:
    """Every run: variant × value × seed (without variants, one curve named ``base``)."""
    curves = dict(variants) if variants else {"base": ()}
    return [
        Point(name, v, seed, (*base, *sets, f"{key}={v}"))
        for name, sets in curves.items()
        for v in values
        for seed in seeds
    ]


def scenario_of(scenario: str, point: Point) -> Scenario:
    return load_scenario(resolve_scenario(scenario), list(point.sets))


def run_point(scenario: str, point: Point) -> dict:
    """One run's figures: per follower settled / settle time / steady RMS / max error after
    settling, and collisions and solver counters over the robots."""
    res = simulate(scenario_of(scenario, point), seed=point.seed)
    m = res.metrics
    followers = {rid: r for rid, r in m["robots"].items() if r["leader"] is not None}
    counters = {
        k: sum(r["counters"].get(k, 0) for r in m["robots"].values()) for k in SOLVER_COUNTERS
    }
    return {
        "variant": point.variant,
        "value": point.value,
        "seed": point.seed,
        "all_settled": all(r["settle_time_s"] is not None for r in followers.values()),
        "settle_time_s": _worst(r["settle_time_s"] for r in followers.values()),
        "steady_rms_m": _worst(r["steady_rms_m"] for r in followers.values()),
        "max_error_after_settle_m": _worst(
            r["max_error_after_settle_m"] for r in followers.values()
        ),
        "collisions": m["collisions"],
        "counters": counters,
        "settle_threshold_m": m["settle_threshold_m"],
    }


def _worst(values: Iterable[float | None]) -> float | None:
    """The largest value; None if any is None (a follower that never settled)."""
    vals = list(values)
    return None if any(v is None for v in vals) else max(vals, default=None)  # type: ignore[type-var]


def prepare(scenario: str, points: Sequence[Point]) -> None:
    """Build (or load) every compiled solver the runs need, once each, here."""
    seen = set()
    for point in points:
        scn = scenario_of(scenario, point)
        params = assembly.mpc_params(scn)
        if (params, scn.controller.codegen) not in seen:
            seen.add((params, scn.controller.codegen))
            mpc_solver(params, scn.controller.codegen)


def _runs(scenario: str, points: Sequence[Point], jobs: int) -> Iterator[dict]:
    if jobs == 1:
        yield from (run_point(scenario, p) for p in points)
        return
    with ProcessPoolExecutor(jobs) as pool:
        yield from pool.map(run_point, [scenario] * len(points), points)


def summarize(runs: Sequence[dict]) -> dict:
    """Per variant, per value (in the order given): the seeds' runs reduced to the worst."""
    out: dict[str, dict[str, dict]] = {}
    for r in runs:
        out.setdefault(r["variant"], {}).setdefault(r["value"], {"runs": []})["runs"].append(r)
    for values in out.values():
        for cell in values.values():
            rs = cell["runs"]
            cell.update(
                seeds=[r["seed"] for r in rs],
                all_settled=all(r["all_settled"] for r in rs),
                settle_time_s=_worst(r["settle_time_s"] for r in rs),
                steady_rms_m=_worst(r["steady_rms_m"] for r in rs),
                max_error_after_settle_m=_worst(r["max_error_after_settle_m"] for r in rs),
                collisions=sum(r["collisions"] for r in rs),
                counters={k: sum(r["counters"][k] for r in rs) for k in SOLVER_COUNTERS},
            )
    return out


def run_study(
    scenario: str,
    key: str,
    values: Sequence[str],
    seeds: Sequence[int],
    base: Sequence[str] = (),
    variants: Mapping[str, Sequence[str]] | None = None,
    jobs: int = 1,
    progress: Callable[[], None] | None = None,
) -> dict:
    """The whole sweep: every run of :func:`grid`, then :func:`summarize`."""
    points = grid(key, values, seeds, base, variants)
    prepare(scenario, points)
    runs = []
    for r in _runs(scenario, points, jobs):
        runs.append(r)
        if progress is not None:
            progress()
    return {
        "scenario": scenario,
        "param": key,
        "values": list(values),
        "seeds": list(seeds),
        "set": list(base),
        "variants": {name: list(s) for name, s in (variants or {"base": ()}).items()},
        "results": summarize(runs),
    }
