"""``synform scenario``: scenarios as the processes see them."""

from __future__ import annotations

import json
from pathlib import Path

import click

from synform.cli.common import config_errors, file_option, load, set_option
from synform.scenario.loading import scenario_from_dict
from synform.tools import formation_gen


@click.group("scenario")
def scenario() -> None:
    """Inspect scenarios (docs/scenario.md)."""


@scenario.command("show")
@click.argument("name_or_path", metavar="NAME|PATH")
@set_option
@config_errors
def show(name_or_path: str, overrides: tuple[str, ...]) -> None:
    """Print the resolved scenario as JSON: validated, every default filled in -- exactly
    the body the emulator serves on ``scenario``; its plugins, resolved, go to stderr."""
    scn = load(name_or_path, overrides)
    click.echo(json.dumps(scn.model_dump(mode="json"), indent=2))
    for p in scn.plugins.values():
        dist = f"{p.distribution} {p.version}" if p.distribution else "no distribution"
        click.echo(f"plugin {p.field} = {p.name}: module {p.module} ({dist})", err=True)


@scenario.command("tree")
@click.option(
    "--agents",
    "n_agents",
    type=click.IntRange(1, formation_gen.MAX_ROBOTS),
    required=True,
    help="Robots in the formation (a balanced tree; the root is `leader`).",
)
@click.option(
    "--branching", type=click.IntRange(1, 32), default=2, show_default=True, help="Tree fan-out."
)
@click.option(
    "--duration", "duration_s", type=click.FloatRange(min=1.0), default=30.0, show_default=True
)
@file_option("--out", "out_path", "Write the TOML here (default: standard output).")
def tree(n_agents: int, branching: int, duration_s: float, out_path: Path | None) -> None:
    """A generated tree formation as a scenario file (the one `bench scale` and `bench sim
    --agents` run): slots on a 2 m grid, clocks and delays like `default`, followers on the
    offset envelope, a leader driving straight at 1 m/s. `synform sim FILE` runs it."""
    raw = formation_gen.tree_scenario(n_agents, branching, duration_s=duration_s)
    scenario_from_dict(raw)  # what it writes is a valid scenario
    text = formation_gen.to_toml(raw)
    if out_path is None:
        click.echo(text, nl=False)
    else:
        out_path.write_text(text)
        click.echo(f"{out_path}: {n_agents} robots")
