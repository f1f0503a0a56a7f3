"""``synform build-solver``: fill the compiled-solver cache before a run."""

from __future__ import annotations

import click

from synform import assembly
from synform.assembly.solver_cache import cache_dir, fell_back
from synform.cli.common import config_errors, console, fail, load, set_option
from synform.scenario.loading import bundled_scenarios


@click.command("build-solver")
@click.argument("scenario", required=False)
@click.option(
    "--all",
    "every",
    is_flag=True,
    help="Every bundled scenario (an image build's step: fails if there is none).",
)
@set_option
@config_errors
def build_solver(scenario: str | None, every: bool, overrides: tuple[str, ...]) -> None:
    """Compile SCENARIO's MPC solver into the cache (later processes only load it). Exits
    1 when a solver that should be compiled is not (no compiler, or it failed)."""
    if every and scenario is not None:
        fail("--all: give no SCENARIO with it")
    names = sorted(bundled_scenarios()) if every else [scenario]
    if not names:
        fail("--all: no bundled scenario found (is the package installed?)")
    failed = []
    with console.status(f"compiling solvers (cache: {cache_dir()})"):
        for name in names:
            backend = assembly.prebuild_solver(load(name, overrides))
            console.print(f"{name}: {backend}" if every else backend or "no robot uses the MPC")
            if backend is not None and fell_back(backend):
                failed.append(name or "default")
    if failed:
        fail(f"no compiled solver for {', '.join(failed)}", 1)
