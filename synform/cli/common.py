"""Options and error handling shared by the subcommands."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.markup import escape

from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.scenario.overrides import apply_overrides
from synform.scenario.schema import Scenario

# Tables stay readable when piped to a file or a CI log (no terminal width to go by).
console = Console() if sys.stdout.isatty() else Console(width=160)
err_console = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=160)

EXIT_CONFIG = 2  # a configuration or usage error: one line on stderr, no traceback


def fail(message: str, code: int = EXIT_CONFIG) -> None:
    """One line on stderr (``message`` is plain text: ``[x]`` in it is no markup) and exit."""
    err_console.print(
        f"[bold red]synform: error:[/] {escape(message)}", highlight=False, soft_wrap=True
    )
    sys.exit(code)


def config_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn ScenarioError into a one-line message and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ScenarioError as exc:
            fail(str(exc))

    return wrapper


def _none_default(help: str) -> str:
    """``--help`` names every default: an optional path's is "none" unless it says one."""
    return help if "default" in help.lower() else f"{help} (default: none)"


def file_option(flag: str, dest: str, help: str) -> Callable[[Any], Any]:
    """An optional option naming a file (``None`` when not given)."""
    kind = click.Path(dir_okay=False, path_type=Path)
    return click.option(flag, dest, type=kind, default=None, help=_none_default(help))


def folder_option(flag: str, dest: str, help: str) -> Callable[[Any], Any]:
    """An optional option naming a folder (``None`` when not given)."""
    kind = click.Path(file_okay=False, path_type=Path)
    return click.option(flag, dest, type=kind, default=None, help=_none_default(help))


metrics_json_option = file_option(
    "--json",
    "json_path",
    "Write the metrics JSON (docs/metrics.md) here.",
)
run_dir_option = folder_option(
    "--out",
    "out_dir",
    "Write a run folder (metrics, time series, events; docs/run_folder.md) here.",
)

set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario value (dotted key, TOML value), e.g. robots.f1.rho_m=2.5.",
)


def load(scenario: str | None, overrides: tuple[str, ...]) -> Scenario:
    """The scenario validated, its plugins resolved and built once (their errors: exit 2)."""
    from synform.assembly import check_plugins

    scn = load_scenario(resolve_scenario(scenario), list(overrides))
    check_plugins(scn)
    return scn


def tree(n_robots: int, overrides: tuple[str, ...], branching: int = 2) -> Scenario:
    """The generated tree formation of ``n_robots`` (``synform scenario tree``), overridden
    and validated like a file."""
    from synform.tools import formation_gen  # the CLI's modules import it lazily

    raw = formation_gen.tree_scenario(n_robots, branching)
    return scenario_from_dict(apply_overrides(raw, list(overrides)))
