"""``synform bench …``: measurements written to JSON (never asserted in tests)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from synform.cli.common import (
    config_errors,
    console,
    fail,
    file_option,
    load,
    set_option,
    tree,
)
from synform.cli.runtime_common import EXIT_RUNTIME
from synform.observe.run_folder import write_json
from synform.tools import formation_gen
from synform.tools.bench import capacity as bench_capacity
from synform.tools.bench import emulator as bench_emulator
from synform.tools.bench import mpc as bench_mpc
from synform.tools.bench import scale as bench_scale
from synform.tools.bench import sim_speed, soak
from synform.tools.bench import tick as bench_tick

json_option = file_option(
    "--json",
    "json_path",
    "Write the results here.",
)


def _emit(result: dict, json_path: Path | None) -> None:
    console.print_json(json.dumps(result))
    if json_path is not None:
        write_json(json_path, result)


@click.group("bench")
def bench() -> None:
    """Benchmarks (results as JSON)."""


@bench.command("mpc")
@click.option(
    "--steps",
    type=click.IntRange(10, 100_000),
    default=600,
    show_default=True,
    help="Closed-loop steps per controller.",
)
@click.option(
    "--clock",
    type=click.Choice(sorted(bench_mpc.CLOCKS)),
    default="wall",
    show_default=True,
    help="Time solves on the wall clock, or in the thread's CPU time (not counting the time "
    "other processes take the core: for a shared machine).",
)
@click.option(
    "--horizon",
    type=click.IntRange(1, 100),
    default=None,
    help="The MPC's horizon N (default: the scenario's, 10).",
)
@json_option
def mpc(steps: int, clock: str, horizon: int | None, json_path: Path | None) -> None:
    """Shipped controller vs CasADi + IPOPT on the same closed loop (also: the slot reference,
    and four sensed obstacles)."""
    with console.status("closed loop") as status:
        result = bench_mpc.run(
            steps,
            progress=lambda name: status.update(f"closed loop: {name}"),
            clock=clock,
            horizon=horizon,
        )
    _emit(result, json_path)


@bench.command("sim")
@click.argument("scenario", required=False)
@click.option(
    "--agents",
    "n_agents",
    type=click.IntRange(1, formation_gen.MAX_ROBOTS),
    help="Time a generated tree of N robots (`synform scenario tree`; default: the SCENARIO).",
)
@click.option("--repeats", type=click.IntRange(1, 100), default=3, show_default=True)
@set_option
@json_option
@config_errors
def sim(
    scenario: str | None,
    n_agents: int | None,
    repeats: int,
    overrides: tuple[str, ...],
    json_path: Path | None,
) -> None:
    """Virtual seconds per wall second of `synform sim` (default scenario), and robot-seconds
    per wall second."""
    if n_agents is not None and scenario is not None:
        raise click.UsageError("give a SCENARIO or --agents, not both")
    scn = load(scenario, overrides) if n_agents is None else tree(n_agents, overrides)
    with console.status(f"sim {scn.name} ×{repeats}"):
        result = sim_speed.run(scn, repeats)
    _emit(result, json_path)


@bench.command("emulator")
@click.option(
    "--rate",
    "rates_hz",
    type=click.FloatRange(min=1, max=200_000),
    multiple=True,
    help="Messages per second (repeatable; default 2000 and 20000).",
)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0.1, max=600),
    default=3.0,
    show_default=True,
    help="Seconds of traffic per rate.",
)
@click.option(
    "--delay",
    "delay_s",
    type=click.FloatRange(min=0, max=10),
    default=0.01,
    show_default=True,
    help="The link's constant delay [s].",
)
@click.option(
    "--shards",
    type=click.IntRange(1, 16),
    default=1,
    show_default=True,
    help="Emulator routers in a mesh, sharing the rate (one link each).",
)
@json_option
def emulator(
    rates_hz: tuple[float, ...],
    duration_s: float,
    delay_s: float,
    shards: int,
    json_path: Path | None,
) -> None:
    """Delivery error (actual minus intended time) and msg/s of the emulator on loopback."""
    with console.status("emulator") as status:
        result = bench_emulator.run(
            rates_hz or (2000.0, 20000.0),
            duration_s,
            delay_s,
            progress=lambda what: status.update(f"emulator: {what}"),
            shards=shards,
        )
    _emit(result, json_path)


@bench.command("scale")
@click.option(
    "--agents",
    "n_agents",
    type=click.IntRange(1, formation_gen.MAX_ROBOTS),
    required=True,
    help="Robots in the generated tree formation (one process each).",
)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=1.0),
    default=60.0,
    show_default=True,
    help="Seconds of true time to run.",
)
@click.option(
    "--branching", type=click.IntRange(1, 32), default=2, show_default=True, help="Tree fan-out."
)
@click.option(
    "--runs",
    "n_runs",
    type=click.IntRange(1, 100),
    default=1,
    show_default=True,
    help="Runs back to back (the JSON then holds every run, and how many held).",
)
@json_option
def scale(
    n_agents: int, duration_s: float, branching: int, n_runs: int, json_path: Path | None
) -> None:
    """N robots of a generated tree formation through `synform up`: deadline misses, jitter,
    CPU and memory per process, emulator messages/s, whether the formation held."""
    with console.status("scale") as status:

        def say(what: str) -> None:
            status.update(f"scale: {what}")

        try:
            if n_runs == 1:
                result = bench_scale.run(n_agents, duration_s, branching, progress=say)
            else:
                result = bench_scale.run_repeated(
                    n_runs, n_agents, say, duration_s=duration_s, branching=branching
                )
        except RuntimeError as exc:
            fail(str(exc), EXIT_RUNTIME)
    _emit(result, json_path)


@bench.command("capacity")
@click.option(
    "--period",
    "period_s",
    type=click.FloatRange(0.01, 1.0),
    default=0.1,
    show_default=True,
    help="Sampling period δ of the generated formations [s].",
)
@click.option(
    "--scenario-template",
    "template",
    type=click.Choice(bench_capacity.TEMPLATES),
    default="tree",
    show_default=True,
    help="The generated formation (a balanced tree, as bench scale's).",
)
@click.option("--min", "lo", type=click.IntRange(1, formation_gen.MAX_ROBOTS), default=2,
              show_default=True, help="Smallest N to try.")  # fmt: skip
@click.option("--max", "hi", type=click.IntRange(1, formation_gen.MAX_ROBOTS), default=200,
              show_default=True, help="Largest N to try.")  # fmt: skip
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=2.0),
    default=20.0,
    show_default=True,
    help="Seconds of true time of each short run.",
)
@click.option(
    "--confirm-duration",
    "confirm_s",
    type=click.FloatRange(min=2.0),
    default=40.0,
    show_default=True,
    help="Seconds of true time of the confirming run.",
)
@click.option(
    "--max-runs",
    type=click.IntRange(1, 20),
    default=5,
    show_default=True,
    help="Short runs at most (then at most two confirming ones).",
)
@json_option
def capacity(
    period_s: float,
    template: str,
    lo: int,
    hi: int,
    duration_s: float,
    confirm_s: float,
    max_runs: int,
    json_path: Path | None,
) -> None:
    """The largest fleet this machine runs validly in real time (max_robots; docs/
    validity.md), by a bounded search over N, with the per-robot CPU of agents, world and
    emulator. It fills the machine: run it on a quiet one."""
    if lo > hi:
        fail(f"--min {lo} is above --max {hi}")
    with console.status("capacity") as status:
        result = bench_capacity.search(
            lo, hi, period_s, duration_s, confirm_s, max_runs, template,
            progress=lambda what: status.update(f"capacity: {what}"),
        )  # fmt: skip
    _emit(result, json_path)


@bench.command("tick")
@click.option(
    "--ticks",
    type=click.IntRange(bench_tick.WARMUP_TICKS + 10, 100_000),
    default=600,
    show_default=True,
    help=f"Instants to run (the first {bench_tick.WARMUP_TICKS} are not timed).",
)
@click.option(
    "--evict-mb",
    type=click.FloatRange(0.0, 4096.0),
    default=64.0,
    show_default=True,
    help="Megabytes written over before each timed instant, as other processes would "
    "between two (0: a warm loop).",
)
@json_option
def tick(ticks: int, evict_mb: float, json_path: Path | None) -> None:
    """One follower's instant in the agent process shell, without a router: its CPU per
    tick and per received trajectory, cold (caches evicted) or warm."""
    with console.status("tick"):
        result = bench_tick.run(ticks, evict_mb)
    _emit(result, json_path)


@bench.command("soak")
@click.argument("scenario", required=False)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=30.0),
    default=600.0,
    show_default=True,
    help="Seconds of true time.",
)
@file_option(
    "--plan",
    "plan_path",
    "Chaos plan repeated every 150 s (default: configs/chaos/soak.toml).",
)
@click.option("--listen", "endpoint", default="tcp/127.0.0.1:7457", show_default=True)
@json_option
@config_errors
def soak_cmd(
    scenario: str | None,
    duration_s: float,
    plan_path: Path | None,
    endpoint: str,
    json_path: Path | None,
) -> None:
    """`synform up --chaos` for a long run (default scenario): what it survived."""
    from synform.scenario.chaos_plan import ChaosError

    scn = load(scenario, ())
    try:
        with console.status(f"soak {scn.name} {duration_s:g} s"):
            result = soak.run(
                scenario or "default", scn, plan_path or soak.default_plan(), duration_s, endpoint
            )
    except ChaosError as exc:
        fail(f"--plan: {exc}")
    _emit(result, json_path)
