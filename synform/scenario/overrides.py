"""``--set dotted.key=value`` overrides, values parsed as TOML."""

from __future__ import annotations

import tomllib
from typing import Any

from synform.scenario.fields import ScenarioError


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"robots.f1.rho_m=2.5"`` -> (["robots", "f1", "rho_m"], 2.5). Values are TOML."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"--set {item!r}: expected dotted.key=value")
    return key.strip().split("."), toml_value(raw)


def toml_value(raw: str) -> Any:
    """A TOML value; a bare word that is not TOML is a string (``delay_mode=naive``)."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    for item in overrides:
        path, value = parse_override(item)
        robots = raw.get("robots")
        # A typo (robots.f9.x) would add a robot, and fail on an unrelated field of it.
        if (
            path[0] == "robots"
            and len(path) > 2
            and isinstance(robots, dict)
            and path[1] not in robots
        ):
            raise ScenarioError(
                f"--set {item!r}: {path[1]!r} is not a robot of the scenario "
                f"(robots: {', '.join(robots)})"
            )
        node: Any = raw
        for i, part in enumerate(path[:-1]):
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"--set {item!r}: no index {part} in {'.'.join(path[:i])}")
                node = node[int(part)]
            else:
                node = node.setdefault(part, {})
                if not isinstance(node, (dict, list)):
                    raise ScenarioError(f"--set {item!r}: {'.'.join(path[: i + 1])} is a value")
        if isinstance(node, list):
            if not path[-1].isdigit() or int(path[-1]) >= len(node):
                raise ScenarioError(f"--set {item!r}: no index {path[-1]}")
            node[int(path[-1])] = value
        else:
            node[path[-1]] = value
    return raw
