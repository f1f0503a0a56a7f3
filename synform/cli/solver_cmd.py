"""``synform build-solver``: fill the compiled-solver cache before a run."""

from __future__ import annotations

import click

from synform import assembly
from synform.agents.control.mpc import MpcController
from synform.agents.control.solver_cache import cache_dir
from synform.cli.common import config_errors, console, load, set_option
from synform.scenario.schema import Scenario


def prebuild_solver(scn: Scenario) -> str | None:
    """Fill the cache with ``scn``'s MPC solver (compiling it if it is not there yet), so
    the processes that start next only load it; its backend, or None without an MPC."""
    if not any(r.controller == "mpc" for r in scn.robots.values()):
        return None
    return MpcController(assembly.mpc_params(scn)).backend


@click.command("build-solver")
@click.argument("scenario", required=False)
@set_option
@config_errors
def build_solver(scenario: str | None, overrides: tuple[str, ...]) -> None:
    """Compile SCENARIO's MPC solver into the cache (later processes only load it)."""
    scn = load(scenario, overrides)
    with console.status(f"compiling the solver (cache: {cache_dir()})"):
        backend = prebuild_solver(scn)
    console.print(backend or "no robot uses the MPC")
