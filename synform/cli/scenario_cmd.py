"""``synform scenario``: scenarios as the processes see them."""

from __future__ import annotations

import json

import click

from synform.cli.common import config_errors, load, set_option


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
