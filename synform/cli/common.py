"""Options and error handling shared by the subcommands."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from rich.console import Console

from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.scenario.schema import Scenario

# Tables stay readable when piped to a file or a CI log (no terminal width to go by).
console = Console() if sys.stdout.isatty() else Console(width=160)
err_console = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=160)

EXIT_CONFIG = 2  # a configuration or usage error: one line on stderr, no traceback


def fail(message: str, code: int = EXIT_CONFIG) -> None:
    err_console.print(f"[bold red]synform: error:[/] {message}", highlight=False, soft_wrap=True)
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


metrics_json_option = click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the metrics JSON (docs/metrics.md) here (default: not written).",
)
run_dir_option = click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write a run folder (metrics, time series, events; docs/run_folder.md) here "
    "(default: none).",
)

set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario value (dotted key, TOML value), e.g. robots.f1.rho_m=2.5.",
)


def load(scenario: str | None, overrides: tuple[str, ...]) -> Scenario:
    return load_scenario(resolve_scenario(scenario), list(overrides))
