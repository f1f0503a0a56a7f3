"""A live check of a deployed router's access control, as an operator runs it against a
secured fleet (``synform deploy check-acl``): log in with one robot's credentials, put
as every other robot, on every link and every pose, and watch with the monitor's
credentials (which may read everything) what arrives. Nothing may."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from synform import wire
from synform.runtime.connect import join_fleet, login_refused, process_overlay
from synform.runtime.transport import Bus, Publisher
from synform.security.acl import agent_process
from synform.security.credentials import SecurityError
from synform.security.forgery_probe import forged_keys_for, probe_forgery

MONITOR = "monitor"


class BusPubSub:
    """What :func:`probe_forgery` needs, on a :class:`Bus`: a put declares a publisher for
    its key once (every put of the probe, forged or allowed, goes the same way)."""

    def __init__(self, bus: Bus) -> None:
        self._bus = bus
        self._pubs: dict[str, Publisher] = {}

    def put(self, key: str, payload: bytes) -> None:
        if key not in self._pubs:
            self._pubs[key] = self._bus.publisher(key)
        self._pubs[key].put(payload)

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> None:
        self._bus.subscribe(key, callback)


@dataclass(frozen=True)
class AclCheck:
    robot: str
    forged: list[str]  # the keys tried
    arrived: list[str]  # those that reached the monitor: empty when the router held


def check_acl(
    endpoint: str, fleet: str, robot: str, secrets_dir: Path, timeout_s: float,
    stop: threading.Event,
) -> AclCheck | None:  # fmt: skip
    """Probe the router at ``endpoint`` with ``robot``'s credentials from ``secrets_dir``
    (which must also hold the monitor's); None if ``stop`` was set first."""
    joined = join_fleet(endpoint, fleet, timeout_s, stop, process_overlay(secrets_dir, MONITOR))
    if joined is None:
        return None
    monitor, scn, _ = joined
    with monitor:
        if robot not in scn.robots:
            raise SecurityError(
                f"--robot {robot}: not a robot of {scn.name!r} ({', '.join(scn.robots)})"
            )
        overlay = process_overlay(secrets_dir, agent_process(robot))
        with Bus.client(
            [endpoint], timeout_s, give_up=stop.is_set, overlay=overlay,
            refused=login_refused(overlay),
        ) as sender:  # fmt: skip
            forged = forged_keys_for(scn, robot)
            arrived = probe_forgery(
                BusPubSub(sender), BusPubSub(monitor), f"{wire.key_prefix(scn.fleet)}/**",
                wire.key_tx(scn.fleet, robot), forged,
            )  # fmt: skip
    return AclCheck(robot, forged, arrived)
