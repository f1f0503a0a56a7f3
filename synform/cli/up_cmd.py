"""``synform up``: the whole distributed system on this machine, one OS process each.

The command validates its options; :func:`synform.runtime.fleet.run_fleet` runs the fleet.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from synform import wire
from synform.cli.common import (
    config_errors,
    console,
    err_console,
    fail,
    file_option,
    folder_option,
    load,
    metrics_json_option,
    set_option,
)
from synform.runtime.capacity import overload_warning
from synform.runtime.fleet import FleetConfigError, FleetRun, run_fleet
from synform.runtime.transport import (
    DEFAULT_ENDPOINT,
    TransportError,
    check_endpoint,
    free_endpoint,
)
from synform.scenario.chaos_plan import ChaosError, load_plan
from synform.scenario.loading import resolve_scenario


@click.command("up")
@click.argument("scenario", required=False)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Seconds of true time to run (default: the scenario's duration_s).",
)
@click.option(
    "--seed", type=int, default=None, help="Seed of the link models (default: the scenario's)."
)
@set_option
@metrics_json_option
@folder_option(
    "--out",
    "out_dir",
    "Write a run folder here (with every process's log in logs/).",
)
@click.option(
    "--listen",
    "endpoint",
    default=None,
    help="The emulator router's endpoint (default: a free loopback port, printed; e.g. "
    f"{DEFAULT_ENDPOINT}).",
)
@click.option(
    "--start-timeout",
    "start_timeout_s",
    type=click.FloatRange(min=1),
    default=90.0,
    show_default=True,
    help="Seconds for every process to come up.",
)
@click.option("--quiet", is_flag=True, help="No live table.")
@click.option(
    "--monitor",
    "monitor",
    is_flag=True,
    help="Watch live in Rerun: the native viewer where a display exists, else the web "
    "viewer on 127.0.0.1 (its URL is printed).",
)
@file_option(
    "--record",
    "record_path",
    "Keep a complete Rerun recording here (with --monitor and --out: OUT/run.rrd).",
)
@click.option(
    "--secure",
    is_flag=True,
    help="Per-process credentials and the router's least-privilege ACL, generated for "
    "this run into a private temporary folder and deleted at its end.",
)
@folder_option(
    "--secrets",
    "secrets_dir",
    "Like --secure, with the credentials of this `synform deploy secrets` folder.",
)
@file_option(
    "--chaos",
    "chaos_path",
    "A chaos plan (TOML): process kills and restarts, clock steps, garbage floods "
    "during the run (docs/reliability.md).",
)
@click.option(
    "--emulators",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Emulator routers: a mesh of this many shards, each robot's agent connected to its "
    'own (docs/network.md, "Several emulator routers").',
)
@click.option(
    "--require-valid",
    is_flag=True,
    help="Exit 3 (after writing the metrics) if the run was invalid: the machine did not "
    "keep its timing (instants without their pose, late deliveries; docs/validity.md).",
)
@config_errors
def up(
    scenario: str | None,
    duration_s: float | None,
    seed: int | None,
    overrides: tuple[str, ...],
    json_path: Path | None,
    out_dir: Path | None,
    endpoint: str | None,
    start_timeout_s: float,
    quiet: bool,
    monitor: bool,
    record_path: Path | None,
    secure: bool,
    secrets_dir: Path | None,
    chaos_path: Path | None,
    emulators: int,
    require_valid: bool,
) -> None:
    """Run SCENARIO (a .toml path or a bundled name; default: default) as a distributed
    system: emulator router, world and one process per robot, over Zenoh, in real time."""
    sets = list(overrides)
    if duration_s is not None:
        sets.append(f"duration_s={duration_s!r}")
    if seed is not None:
        sets.append(f"seed={seed}")
    scn = load(scenario, tuple(sets))  # validated here: a bad scenario starts nothing
    plan = None
    if chaos_path is not None:
        try:
            shards = tuple(wire.emulator_name(i, emulators) for i in range(1, emulators + 1))
            plan = load_plan(chaos_path, scn, ("world", *shards))
        except ChaosError as exc:
            fail(f"--chaos: {exc}")
    if (warning := overload_warning(len(scn.robots), scn.period_s)) is not None:
        err_console.print(f"[yellow]synform up: warning:[/] {warning}", highlight=False)
    if endpoint is None:  # two runs on one machine never clash
        endpoint = free_endpoint()
        err_console.print(f"router endpoint: {endpoint}", highlight=False)
    try:
        check_endpoint(endpoint)
    except TransportError as exc:
        fail(f"--listen: {exc}")
    run = FleetRun(
        scenario_path=resolve_scenario(scenario),
        scenario=scn,
        endpoint=endpoint,
        overrides=sets,
        json_path=json_path,
        out_dir=out_dir,
        start_timeout_s=start_timeout_s,
        quiet=quiet,
        monitor=monitor,
        record_path=record_path,
        secure=secure,
        secrets_dir=secrets_dir,
        plan=plan,
        emulators=emulators,
        require_valid=require_valid,
    )
    try:
        code = run_fleet(run, console, err_console)
    except FleetConfigError as exc:
        fail(str(exc))
    sys.exit(code)
