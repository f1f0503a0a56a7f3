"""``synform deploy compose|secrets``: deployment files generated from a scenario."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

import click
from rich.table import Table

from synform.cli.common import config_errors, console, fail, file_option, folder_option, set_option
from synform.cli.runtime_common import (
    EXIT_RUNTIME,
    connect_option,
    connect_timeout_option,
    fleet_option,
    runtime_errors,
)
from synform.runtime.realtime import stop_on_signals
from synform.scenario.loading import bundled_scenarios, load_scenario, resolve_scenario
from synform.security.acl import ROUTER, agent_process, client_processes
from synform.security.credentials import DICTIONARY_FILE, SecurityError, write_secrets
from synform.tools.acl_check import check_acl
from synform.tools.deploy_compose import (
    RelativePathsError,
    agent_service,
    compose_yaml,
    scenario_source,
)


@click.group("deploy")
def deploy() -> None:
    """Files to run a scenario across containers or machines (docs/deployment.md)."""


def compose_text(
    scenario: str,
    overrides: tuple[str, ...],
    compose_dir: Path,
    secrets_dir: Path | None = None,
    folderless: bool = False,
) -> str:
    """The compose file for ``scenario`` as the user named it, to live in ``compose_dir``;
    with ``secrets_dir`` (a path as the user gave it), every service logs in.
    ``folderless``: for standard output (see :func:`compose_yaml`)."""
    path = resolve_scenario(scenario)
    scn = load_scenario(path, list(overrides))
    bundled = bundled_scenarios().get(scenario) == path
    source = scenario_source(scenario, path, bundled, compose_dir, overrides)
    sets = [arg for item in overrides for arg in ("--set", item)]
    login = ["--secrets", str(secrets_dir)] if secrets_dir is not None else []
    command_line = "synform deploy compose " + shlex.join([scenario, *sets, *login])
    relative = None
    if secrets_dir is not None:
        relative = os.path.relpath(secrets_dir.resolve(), compose_dir.resolve())
    return compose_yaml(scn, source, compose_dir, command_line, relative, folderless)


@deploy.command("compose")
@click.argument("scenario")
@set_option
@file_option(
    "--out",
    "out",
    "Write the compose file here (default: standard output, when no path in it is "
    "relative to its folder).",
)
@folder_option(
    "--secrets",
    "secrets_dir",
    "A `synform deploy secrets` folder: each service mounts its own file and logs in.",
)
@config_errors
def compose(
    scenario: str, overrides: tuple[str, ...], out: Path | None, secrets_dir: Path | None
) -> None:
    """A Docker Compose file for SCENARIO (a .toml path or a bundled name): the emulator
    router, the world, the monitor and one service per robot."""
    compose_dir = out.parent if out is not None else Path.cwd()
    try:
        text = compose_text(scenario, overrides, compose_dir, secrets_dir, out is None)
    except RelativePathsError as exc:
        fail(str(exc))
    if out is None:
        click.echo(text, nl=False)
        return
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    except OSError as exc:
        fail(f"--out {out}: {exc.strerror or exc}")
    scn = load_scenario(resolve_scenario(scenario), list(overrides))
    robots = ", ".join(agent_service(r) for r in scn.robots)
    console.print(f"wrote {out}: emulator, world, monitor, {robots}")


@deploy.command("secrets")
@click.argument("scenario")
@set_option
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for the credentials (created 0700; every file 0600).",
)
@click.option("--force", is_flag=True, help="Replace credentials already in --out.")
@config_errors
def secrets(scenario: str, overrides: tuple[str, ...], out_dir: Path, force: bool) -> None:
    """Per-process Zenoh users and passwords for SCENARIO, and the router's access control
    (default deny; each process may do only what its role needs)."""
    scn = load_scenario(resolve_scenario(scenario), list(overrides))
    if (out_dir / DICTIONARY_FILE).exists() and not force:
        fail(
            f"--out {out_dir}: holds credentials already; --force replaces them "
            f"(every process then needs its new file)"
        )
    try:
        files = write_secrets(scn, out_dir)
    except SecurityError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"--out {out_dir}: {exc.strerror or exc}")
    table = Table(title=f"credentials for {scn.name} (fleet {scn.fleet})")
    table.add_column("process")
    table.add_column("file (keep on its machine only)")
    table.add_row(ROUTER, f"{files[ROUTER]} + {out_dir / DICTIONARY_FILE}")
    for process in client_processes(scn):
        table.add_row(process, str(files[process]))
    console.print(table)


@deploy.command("check-acl")
@click.option("--robot", required=True, help="Whose credentials to probe with (agent/ROBOT).")
@connect_option
@fleet_option
@connect_timeout_option
@click.option(
    "--secrets",
    "secrets_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="A folder holding agent/ROBOT.json and monitor.json (`synform deploy secrets`).",
)
@config_errors
@runtime_errors
def check_acl_cmd(
    robot: str, endpoint: str, fleet: str, connect_timeout_s: float, secrets_dir: Path
) -> None:
    """Against a running, secured router: log in as ROBOT's agent and put as every other
    robot, on every link and every pose, while the monitor's session watches. Exits 1 if
    any such put arrived (the router's access control let ROBOT impersonate another)."""
    check = check_acl(endpoint, fleet, robot, secrets_dir, connect_timeout_s, stop_on_signals())
    if check is None:
        return
    if check.arrived:
        fail(
            f"{agent_process(robot)} could put on {len(check.arrived)} of {len(check.forged)} "
            f"keys it must not: {', '.join(check.arrived)}",
            EXIT_RUNTIME,
        )
    console.print(
        f"{agent_process(robot)}'s credentials: none of {len(check.forged)} forged puts "
        f"(other robots' tx, cmd and telemetry, every link and pose) reached the monitor; "
        f"its own tx did",
        highlight=False,
    )
