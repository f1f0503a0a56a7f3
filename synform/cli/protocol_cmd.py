"""``synform protocol``: the wire contract in machine-readable form."""

from __future__ import annotations

import json
from typing import Any

import click

from synform.cli.common import fail
from synform.wire.schemas import BASE_URI, schema_names, schema_text


@click.group("protocol")
def protocol() -> None:
    """The wire contract (docs/protocol.md) in machine-readable form."""


@protocol.command("schema")
@click.argument("name", required=False)
@click.option(
    "--from-model",
    is_flag=True,
    help="scenario_body only: generate it from the scenario model instead of the shipped file.",
)
def schema(name: str | None, from_model: bool) -> None:
    """Print payload NAME's JSON Schema (draft 2020-12); without NAME, list the schemas."""
    if from_model:
        if name != "scenario_body":
            fail("--from-model: only for scenario_body")
        click.echo(json.dumps(scenario_body_schema(), indent=2))
        return
    if name is None:
        click.echo("\n".join(schema_names()))
        return
    try:
        click.echo(schema_text(name), nl=False)
    except KeyError:
        fail(f"schema {name!r}: expected one of {', '.join(schema_names())}")


def scenario_body_schema() -> dict[str, Any]:
    """The scenario's JSON Schema as the model states it (the served scenario's body)."""
    from synform.scenario.schema import Scenario

    body = Scenario.model_json_schema(mode="serialization")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": BASE_URI + "scenario_body.json",
        **body,
    }
