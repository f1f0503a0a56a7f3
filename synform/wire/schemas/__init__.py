"""JSON Schema (draft 2020-12) of every payload, shipped as ``<name>.json`` beside this module
(``docs/protocol.md``, "Schemas"). A schema describes the msgpack map as decoded: msgpack
``bin`` has no JSON type, so a field that must be one says ``"x-msgpack-type": "bin"``.
``link_stats`` and ``scenario_body`` are parts that other schemas refer to by ``$ref``.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

BASE_URI = "https://synform.invalid/wire/v1/"


def schema_names() -> list[str]:
    """Every shipped schema, by name."""
    root = resources.files(__name__)
    return sorted(p.name.removesuffix(".json") for p in root.iterdir() if p.name.endswith(".json"))


def schema_text(name: str) -> str:
    """The shipped file of schema ``name``; KeyError if there is none."""
    if name not in schema_names():
        raise KeyError(name)
    return (resources.files(__name__) / f"{name}.json").read_text()


def load_schema(name: str) -> dict[str, Any]:
    return json.loads(schema_text(name))
