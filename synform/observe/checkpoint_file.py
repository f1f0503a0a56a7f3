"""The world's checkpoint file in its run folder (``RUN_DIR/checkpoint.bin``, docs/run_folder.md).

A header line, the SHA-256 of the body, and the body: the state of
``sim_world.checkpoint.checkpoint`` as msgpack. Written to a temporary file beside it and
renamed over it, so a reader sees the previous checkpoint or the new one, whole, whatever
moment the writer is killed at (a process crash; no fsync, so not a host crash). A file
that is not one, truncated or altered is refused with :class:`CheckpointError`.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import msgpack

from synform.sim_world.checkpoint import CheckpointError

MAGIC = b"synform world checkpoint\n"
_DIGEST = 32


def write_checkpoint(path: Path, state: dict[str, Any]) -> int:
    """Replace ``path`` by ``state`` atomically; the bytes written."""
    return write_packed(path, pack_checkpoint(state))


def pack_checkpoint(state: dict[str, Any]) -> bytes:
    """The body of a checkpoint file (encode under the world's lock, write outside it)."""
    return msgpack.packb(state, use_bin_type=True)


def write_packed(path: Path, body: bytes) -> int:
    """Replace ``path`` by a checkpoint of ``body`` (from :func:`pack_checkpoint`)."""
    data = MAGIC + hashlib.sha256(body).digest() + body
    tmp = path.with_name(f".{path.name}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return len(data)


def read_checkpoint(path: Path) -> object | None:
    """The state in ``path``; None if there is no such file."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise CheckpointError(f"{path}: unreadable ({exc.strerror})") from None
    if not data.startswith(MAGIC):
        raise CheckpointError(f"{path}: not a world checkpoint")
    digest, body = data[len(MAGIC) : len(MAGIC) + _DIGEST], data[len(MAGIC) + _DIGEST :]
    if hashlib.sha256(body).digest() != digest:
        raise CheckpointError(f"{path}: corrupt (its digest does not match its contents)")
    try:
        return msgpack.unpackb(body, raw=False)
    except Exception as exc:  # msgpack raises several unrelated types
        raise CheckpointError(f"{path}: not msgpack ({type(exc).__name__})") from None


def remove_checkpoint(path: Path) -> None:
    path.unlink(missing_ok=True)
