"""Joining a fleet: a client session on the router, logged in with this process's
credentials, and the scenario the emulator serves, validated like a file."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from synform import wire
from synform.runtime.transport import Bus, Refused, TransportError
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import scenario_from_dict
from synform.scenario.schema import Scenario
from synform.security.credentials import load_overlay, overlay_user
from synform.security.diagnostics import diagnose_connect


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
