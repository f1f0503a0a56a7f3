"""``synform build-solver``: fill the compiled-solver cache before a run."""

from __future__ import annotations

import click

from synform import assembly
from synform.assembly.solver_cache import cache_dir
from synform.cli.common import config_errors, console, load, set_option


@click.command("build-solver")
@click.argument("scenario", required=False)
@set_option
@config_errors
def build_solver(scenario: str | None, overrides: tuple[str, ...]) -> None:
    """Compile SCENARIO's MPC solver into the cache (later processes only load it)."""
    scn = load(scenario, overrides)
    with console.status(f"compiling the solver (cache: {cache_dir()})"):
        backend = assembly.prebuild_solver(scn)
    console.print(backend or "no robot uses the MPC")
