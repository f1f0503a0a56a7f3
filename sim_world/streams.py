"""The world models' random streams (pure): one per robot and purpose, from the run's seed.

A stream depends only on (seed, robot id, purpose), so each robot's draws are the same
whichever shell runs it and however many other robots there are. A stream's state is
plain values (its 128-bit words as hex strings, which any checkpoint codec carries), so a
resumed world continues it.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

NOISE, SLIP = 1, 2  # purposes


def robot_rng(seed: int, rid: str, purpose: int) -> np.random.Generator:
    entropy = [seed, zlib.crc32(rid.encode()), purpose]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    s = rng.bit_generator.state
    return {
        "state": format(s["state"]["state"], "x"),
        "inc": format(s["state"]["inc"], "x"),
        "has_uint32": int(s["has_uint32"]),
        "uinteger": int(s["uinteger"]),
    }


def rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    bg = np.random.PCG64()
    bg.state = {
        "bit_generator": "PCG64",
        "state": {"state": int(state["state"], 16), "inc": int(state["inc"], 16)},
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }
    return np.random.Generator(bg)
