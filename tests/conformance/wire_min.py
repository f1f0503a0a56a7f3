"""The wire format as docs/protocol.md states it, from scratch: keys, envelope, the state
CRC, eq. 5 and eq. 10. No synform import (this is what an outside implementation writes)."""

from __future__ import annotations

import json
import math
import struct
import time
import zlib
from typing import Any

import msgpack
import zenoh

VERSION = 1


def session(endpoint: str, timeout_s: float = 90.0) -> zenoh.Session:
    """A Zenoh client of the fleet's router, scouting off (docs/protocol.md, "Transport");
    retried until the router accepts (it may still be starting)."""
    cfg = {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise


def key(fleet: str, *chunks: str) -> str:
    return "/".join(("synform", fleet, *chunks))


def pack(kind: str, **fields: Any) -> bytes:
    return msgpack.packb({"v": VERSION, "kind": kind, **fields}, use_bin_type=True)


def unpack(payload: bytes, kind: str) -> dict[str, Any] | None:
    """The map if it is a ``kind`` payload of this version, else None."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception:
        return None
    if not isinstance(obj, dict) or obj.get("v") != VERSION or obj.get("kind") != kind:
        return None
    return obj


def state_crc(robot: str, epoch: int, seq: int, stime: float, period: float, rows: int,
              traj: bytes) -> int:  # fmt: skip
    head = struct.pack("<QQddI", epoch, seq, stime, period, rows)
    return zlib.crc32(robot.encode() + head + traj)


def traj_rows(traj: bytes, rows: int) -> list[tuple[float, ...]]:
    vals = struct.unpack(f"<{rows * 5}d", traj)
    return [vals[5 * k : 5 * k + 5] for k in range(rows)]


def slot(leader: tuple[float, float, float], rho: float, phi: float) -> tuple[float, float]:
    """Eq. 5: the follower's desired position (its centre) behind its leader."""
    x, y, th = leader
    return x - rho * math.cos(phi + th), y - rho * math.sin(phi + th)


def error_eq10(follower: tuple[float, float, float], leader: tuple[float, float, float],
               rho: float, phi: float, d: float) -> tuple[float, float, float]:  # fmt: skip
    """Eq. 10: the slot's handling point minus the follower's, in the follower's frame."""
    xi, yi, thi = follower
    xj, yj, thj = leader
    dth = thj - thi
    c, s = math.cos(thi), math.sin(thi)
    ex = (xj - xi) * c + (yj - yi) * s - rho * math.cos(phi + dth) + d * math.cos(dth) - d
    ey = (yj - yi) * c - (xj - xi) * s - rho * math.sin(phi + dth) + d * math.sin(dth)
    return ex, ey, math.atan2(math.sin(dth), math.cos(dth))
