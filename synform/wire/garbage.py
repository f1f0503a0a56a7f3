"""Hostile payloads for chaos floods and fuzzing: for every key of a fleet, the decoder that
guards it and payloads that decoder must refuse.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import msgpack
import numpy as np

from synform import wire
from synform.messages import CommandMsg, PoseMsg, StateMsg, Telemetry

_HOSTILE: tuple[Any, ...] = (
    math.nan,
    math.inf,
    -math.inf,
    1e300,
    -1,
    -(2**63),
    2**64 - 1,
    True,
    None,
    "",
    "x" * 100,
    b"\xff" * 9,
    [],
    {},
    [1.0, 2.0],
    {"v": 1},
    0.5,
)


def decoders(
    fleet: str, robots: Sequence[str], links: Iterable[tuple[str, str]]
) -> dict[str, Callable[[bytes], object]]:
    """Every key of the fleet a process subscribes to, with the decoder that guards it."""
    out: dict[str, Callable[[bytes], object]] = {
        wire.key_chaos(fleet): wire.decode_chaos_event,
        wire.key_emulator_stats(fleet): wire.decode_emulator_stats,
    }
    for rid in robots:
        out[wire.key_tx(fleet, rid)] = wire.decode_state
        out[wire.key_cmd(fleet, rid)] = wire.decode_cmd
        out[wire.key_pose(fleet, rid)] = wire.decode_pose
        out[wire.key_pose_next(fleet, rid)] = wire.decode_pose
        out[wire.key_telemetry(fleet, rid)] = wire.decode_telemetry
        out[wire.key_clock_control(fleet, rid)] = wire.decode_clock_fault
    for s, r in links:
        out[wire.key_rx(fleet, r, s)] = wire.decode_state
    return out


def templates(robot: str) -> dict[Callable[[bytes], object], bytes]:
    """A valid payload per decoder: what garbage is mutated from."""
    traj = np.zeros((3, 5))
    tel = Telemetry(
        robot,
        1,
        1,
        1,
        0.0,
        "control",
        "fresh",
        (0.0, 0.0, 0.0),
        (0.0, 0.0),
        1,
        0.0,
        0,
        False,
        0.1,
        0.0,
        0.1,
        0.1,
        0,
        0,
        {},
        0.0,
        1.0,
    )
    stats = {
        "pid": 1,
        "cpu_s": 0.0,
        "rss_mb": 1.0,
        "t_s": 0.0,
        "links": {},
        "relay": {},
        "unknown_sender": 0,
        "pending": 0,
        "lateness_ms": {"n": 0, "p50": None, "p99": None, "max": None},
        "fault_commands": {"applied": 0, "refused": 0},
    }
    return {
        wire.decode_state: wire.encode_state(StateMsg(robot, 1, 1, 0.0, 0.1, traj)),
        wire.decode_cmd: wire.encode_cmd(CommandMsg(robot, 1, 1, 0.0, 0.0)),
        wire.decode_pose: wire.encode_pose(PoseMsg(robot, 0.0, 0.0, 0.0, 0.0)),
        wire.decode_telemetry: wire.encode_telemetry(tel),
        wire.decode_clock_fault: wire.encode_clock_fault(robot, 1.0, None),
        wire.decode_chaos_event: wire.encode_chaos_event(0, "kill", robot, 0.0, "start", 3.0),
        wire.decode_emulator_stats: wire.encode_emulator_stats(stats),
    }


def _mutate(rng: random.Random, valid: bytes) -> bytes:
    how = rng.randrange(5)
    if how == 0:  # random bytes
        return rng.randbytes(rng.randrange(0, 200))
    if how == 1:  # truncated
        return valid[: rng.randrange(len(valid))]
    if how == 2:  # one byte changed
        i = rng.randrange(len(valid))
        return valid[:i] + bytes([valid[i] ^ rng.randrange(1, 256)]) + valid[i + 1 :]
    obj = msgpack.unpackb(valid, raw=False)
    if how == 3:  # one field hostile
        obj[rng.choice(sorted(obj))] = rng.choice(_HOSTILE)
    else:  # one field missing
        del obj[rng.choice(sorted(obj))]
    return msgpack.packb(obj, use_bin_type=True)


def garbage(rng: random.Random, decode: Callable[[bytes], object], valid: bytes) -> bytes:
    """A payload ``decode`` refuses, mutated from ``valid`` (never a valid forgery)."""
    for _ in range(8):
        out = _mutate(rng, valid)
        try:
            decode(out)
        except wire.WireError:
            return out
    return b"\xc1"  # msgpack's one never-used byte
