"""Reading scenarios: a TOML file or a bundled name, overrides applied, validated."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import (
    ValidationError,
)

from synform.scenario.fields import ScenarioError, format_error
from synform.scenario.overrides import apply_overrides
from synform.scenario.schema import Scenario


def scenario_from_dict(raw: dict[str, Any], base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario; relative files (delay tables) are under ``base_dir``."""
    try:
        return Scenario.model_validate(raw, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise ScenarioError(format_error(exc)) from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    raw.setdefault("name", path.stem)
    return scenario_from_dict(apply_overrides(raw, overrides or []), path.parent)


def bundled_scenarios() -> dict[str, Path]:
    """Scenarios shipped with the package (the repository's ``configs/``)."""
    from importlib import resources

    root = resources.files("synform.configs")
    return {
        p.name.removesuffix(".toml"): Path(str(p))
        for p in root.iterdir()
        if p.name.endswith(".toml")
    }


def resolve_scenario(name_or_path: str | None) -> Path:
    """A file path, or the name of a bundled scenario (``default``, ``paper_4_3``, ...)."""
    if name_or_path is None:
        name_or_path = "default"
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    bundled = bundled_scenarios()
    if name_or_path in bundled:
        return bundled[name_or_path]
    raise ScenarioError(
        f"{name_or_path}: no such file or bundled scenario (bundled: {', '.join(sorted(bundled))})"
    )
