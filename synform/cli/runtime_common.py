"""What the distributed-runtime commands share: endpoint and credential options, logging,
the scenario fetched from the router, and turning transport failures (a refused login
among them) into one-line errors."""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Callable
from typing import Any

import click

from synform import wire
from synform.cli.common import EXIT_CONFIG, fail, folder_option
from synform.runtime.supervisor import EXIT_RUNTIME
from synform.runtime.transport import DEFAULT_ENDPOINT, EndpointError, TransportError
from synform.security.credentials import SecurityError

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

secrets_option = folder_option(
    "--secrets",
    "secrets_dir",
    "Folder written by `synform deploy secrets`: log in with this process's own "
    "credentials (the emulator: enforce the access control; default: none, no access "
    "control). docs/deployment.md.",
)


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


def client_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """What every client of a running fleet takes: the router's endpoint, the fleet, how
    long to keep trying to reach it, and its credentials."""
    for option in (secrets_option, connect_timeout_option, fleet_option, connect_option):
        fn = option(fn)
    return fn
