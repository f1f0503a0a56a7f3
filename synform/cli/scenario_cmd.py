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
    the body the emulator serves on ``scenario``."""
    click.echo(json.dumps(load(name_or_path, overrides).model_dump(mode="json"), indent=2))
