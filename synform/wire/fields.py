"""Field rules every decoder shares, the payload envelope and the limits.

Every payload is a msgpack map with ``"v": SCHEMA_VERSION`` and a ``"kind"``.
Decoders validate types, ranges and finiteness and raise :class:`WireError` on any
deviation; callers count and drop, so hostile input never reaches the core.
The payloads are documented in ``docs/protocol.md``.
"""

from __future__ import annotations

import math
import re
from typing import Any

import msgpack

from synform.messages import ID_PATTERN

SCHEMA_VERSION = 1


MAX_PAYLOAD_BYTES = 64 * 1024


MAX_STATS_BYTES = 4 * 1024 * 1024  # emulator stats and fault replies carry histograms


MAX_TEXT_LEN = 4096  # fault commands and their one-line replies


MAX_LINKS = 10_000


MAX_TRAJ_ROWS = 512


MAX_ID_LEN = 64


MAX_COUNTERS = 64


MAX_SPEED = 1e3  # |v| [m/s] and |ω| [rad/s] a command may carry at most


class WireError(ValueError):
    """A payload that does not follow the contract (the message says which field)."""


def _pack(kind: str, body: dict[str, Any]) -> bytes:
    return msgpack.packb({"v": SCHEMA_VERSION, "kind": kind, **body}, use_bin_type=True)


def _unpack(payload: bytes, kind: str, max_bytes: int = MAX_PAYLOAD_BYTES) -> dict[str, Any]:
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise WireError("payload: not bytes")
    if len(payload) > max_bytes:
        raise WireError(f"payload: {len(payload)} bytes exceeds {max_bytes}")
    try:
        obj = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise WireError(f"payload: not msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise WireError("payload: not a map")
    if type(obj.get("v")) is not int or obj["v"] != SCHEMA_VERSION:  # not True, not 1.0
        raise WireError(f"v: expected schema version {SCHEMA_VERSION}, got {obj.get('v')!r}")
    if obj.get("kind") != kind:
        raise WireError(f"kind: expected {kind!r}, got {obj.get('kind')!r}")
    return obj


def field_str(obj: dict[str, Any], name: str) -> str:
    val = obj.get(name)
    if not isinstance(val, str) or not 0 < len(val) <= MAX_ID_LEN:
        raise WireError(f"{name}: expected a non-empty string of at most {MAX_ID_LEN} chars")
    return val


LINK_NAME = re.compile(f"^{ID_PATTERN}->{ID_PATTERN}$")


def field_link_name(name: Any) -> str:
    """A link's name, ``sender->receiver`` (two robot ids: longer than any one id)."""
    if not isinstance(name, str) or not LINK_NAME.match(name):
        raise WireError(f"link name: expected 'sender->receiver' of robot ids, got {name!r:.80}")
    return name


def field_text(obj: dict[str, Any], name: str, max_len: int = MAX_TEXT_LEN) -> str:
    val = obj.get(name)
    if not isinstance(val, str) or len(val) > max_len:
        raise WireError(f"{name}: expected a string of at most {max_len} chars")
    return val


def field_int(obj: dict[str, Any], name: str, lo: int = 0, hi: int = 2**53) -> int:
    val = obj.get(name)
    if isinstance(val, bool) or not isinstance(val, int) or not lo <= val <= hi:
        raise WireError(f"{name}: expected an integer in [{lo}, {hi}]")
    return val


def field_float(obj: dict[str, Any], name: str, lo: float = -1e12, hi: float = 1e12) -> float:
    val = obj.get(name)
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise WireError(f"{name}: expected a number")
    val = float(val)
    if not (math.isfinite(val) and lo <= val <= hi):
        raise WireError(f"{name}: expected a finite number in [{lo}, {hi}]")
    return val


def field_opt_float(
    obj: dict[str, Any], name: str, lo: float = -1e12, hi: float = 1e12
) -> float | None:
    return None if obj.get(name) is None else field_float(obj, name, lo, hi)


def field_opt_int(obj: dict[str, Any], name: str, lo: int = 0, hi: int = 2**53) -> int | None:
    return None if obj.get(name) is None else field_int(obj, name, lo, hi)


def field_bool(obj: dict[str, Any], name: str) -> bool:
    val = obj.get(name)
    if not isinstance(val, bool):
        raise WireError(f"{name}: expected true or false")
    return val


def field_counters(obj: dict[str, Any], name: str) -> dict[str, int]:
    val = obj.get(name)
    if not isinstance(val, dict) or len(val) > MAX_COUNTERS:
        raise WireError(f"{name}: expected a map of at most {MAX_COUNTERS} counters")
    return {field_str({"k": k}, "k"): field_int(val, k) for k in val}


def _field_choice(obj: dict[str, Any], name: str, choices: tuple[str, ...]) -> str:
    val = obj.get(name)
    if val not in choices:
        raise WireError(f"{name}: expected one of {choices}")
    return val
