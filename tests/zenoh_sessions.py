"""Raw Zenoh sessions on loopback for the security tests, with the shape
``synform.security.probe_forgery`` needs (``put``, ``subscribe``)."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from typing import Any

import zenoh

from synform.security.credentials import merge_config

_NO_SCOUTING = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def router_config(endpoint: str, overlay: dict[str, Any] | None = None) -> dict[str, Any]:
    base = {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": {**_NO_SCOUTING, "delay": 0},
    }
    return merge_config(base, overlay or {})


def client_config(endpoint: str, overlay: dict[str, Any] | None = None) -> dict[str, Any]:
    base = {"mode": "client", "connect": {"endpoints": [endpoint]}, "scouting": _NO_SCOUTING}
    return merge_config(base, overlay or {})


def parse(config: dict[str, Any]) -> zenoh.Config:
    return zenoh.Config.from_json5(json.dumps(config))


class Session:
    """One Zenoh session and what it declared (undeclared again by ``close``)."""

    def __init__(self, config: dict[str, Any]) -> None:
        zenoh.init_log_from_env_or("off")  # refusals are the point here, not log noise
        self.z = zenoh.open(parse(config))
        self._declared: list[Any] = []

    def keep(self, obj: Any) -> Any:
        self._declared.append(obj)
        return obj

    def publisher(self, key: str) -> Any:
        return self.keep(self.z.declare_publisher(key, express=True))

    def put(self, key: str, payload: bytes) -> None:
        self.z.put(key, payload)

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> None:
        self.keep(
            self.z.declare_subscriber(
                key, lambda s: callback(str(s.key_expr), s.payload.to_bytes())
            )
        )

    def close(self) -> None:
        for d in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                d.undeclare()
        self.z.close()
