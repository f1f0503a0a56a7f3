"""What the distributed-runtime commands share: endpoint and credential options, logging,
the scenario fetched from the router, and turning transport failures (a refused login
among them) into one-line errors."""

from __future__ import annotations

import functools
import logging
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from synform import wire
from synform.cli.common import EXIT_CONFIG, fail
from synform.runtime.transport import DEFAULT_ENDPOINT, Bus, EndpointError, Refused, TransportError
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import scenario_from_dict
from synform.scenario.schema import Scenario
from synform.security.credentials import SecurityError, load_overlay, overlay_user
from synform.security.diagnostics import diagnose_connect

EXIT_RUNTIME = 1  # the run itself failed (a router unreachable, a process lost)

connect_option = click.option(
    "--connect",
    "endpoint",
    default=DEFAULT_ENDPOINT,
    show_default=True,
    help="The emulator router's endpoint.",
)
fleet_option = click.option(
    "--fleet",
    default=wire.DEFAULT_FLEET,
    show_default=True,
    help="Fleet name: the key prefix synform/<fleet>/.",
)
connect_timeout_option = click.option(
    "--connect-timeout",
    "connect_timeout_s",
    type=click.FloatRange(min=0),
    default=30.0,
    show_default=True,
    help="Seconds to keep trying to reach the router and fetch the scenario.",
)

secrets_option = click.option(
    "--secrets",
    "secrets_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder written by `synform deploy secrets`: log in with this process's own "
    "credentials (the emulator: enforce the access control). docs/deployment.md.",
)


def process_overlay(secrets_dir: Path | None, process: str) -> dict[str, Any] | None:
    """``process``'s Zenoh config overlay from ``--secrets`` (None without credentials)."""
    return None if secrets_dir is None else load_overlay(secrets_dir, process)


def login_refused(overlay: dict[str, Any] | None) -> Refused:
    """For :meth:`Bus.client`: why a router refused the session of ``overlay``'s user."""
    user = overlay_user(overlay)

    def why(endpoint: str) -> str | None:
        diag = diagnose_connect(endpoint, user)
        return diag.message if diag.kind == "refused" else None

    return why


def setup_logging(name: str) -> None:
    logging.basicConfig(
        level=logging.INFO,
        format=f"%(asctime)s {name}[%(process)d] %(levelname)s %(message)s",
        stream=sys.stderr,
    )


def runtime_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """TransportError -> one line on stderr, exit code 1 (2 for a malformed endpoint or
    an unusable secrets folder)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (EndpointError, SecurityError) as exc:
            fail(str(exc), EXIT_CONFIG)
        except TransportError as exc:
            fail(str(exc), EXIT_RUNTIME)

    return wrapper


def fetch_scenario(
    bus: Bus, fleet: str, timeout_s: float, stop: threading.Event | None = None
) -> tuple[Scenario, int] | None:
    """The scenario the emulator serves, validated like a file, and the emulator's pid
    (None if ``stop`` was set first)."""
    deadline = time.monotonic() + timeout_s
    key = wire.key_scenario(fleet)
    while stop is None or not stop.is_set():
        for _, payload in bus.get(key, timeout_s=1.0):
            try:
                raw, pid = wire.decode_scenario(payload)
            except wire.WireError as exc:
                raise ScenarioError(f"{key}: {exc}") from None
            return scenario_from_dict(raw), pid
        if time.monotonic() >= deadline:
            raise TransportError(
                f"no scenario on {key} within {timeout_s:g} s (is the emulator up?)"
            )
        time.sleep(0.1)
    return None


def join_fleet(
    endpoint: str,
    fleet: str,
    timeout_s: float,
    stop: threading.Event,
    overlay: dict[str, Any] | None = None,
) -> tuple[Bus, Scenario, int] | None:
    """Connect to the router (logging in with ``overlay``'s credentials) and fetch the
    scenario; None if stopped meanwhile."""
    try:
        bus = Bus.client(
            [endpoint], timeout_s, give_up=stop.is_set, overlay=overlay,
            refused=login_refused(overlay),
        )  # fmt: skip
    except TransportError:
        if stop.is_set():
            return None
        raise
    try:
        got = fetch_scenario(bus, fleet, timeout_s, stop)
    except BaseException:
        bus.close()
        raise
    if got is None:
        bus.close()
        return None
    return bus, *got
