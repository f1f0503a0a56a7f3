"""The world's checkpoint files in its run folder (docs/run_folder.md): a head
(``checkpoint.bin``) and a journal beside it (``checkpoint.log``).

Each checkpoint of ``sim_world.checkpoint.Checkpointer`` appends its chunk to the journal
(a frame: length, SHA-256, msgpack body), then replaces the head -- a header line, the
SHA-256 of the rest, the journal's length that this head vouches for, the msgpack body --
by writing a temporary file and renaming it over the old one. Whatever moment the writer
is killed at (a process crash; there is no fsync, so not a host crash), a reader finds a
whole head, and the journal up to the length it names is whole; bytes after it (a chunk
whose head never came) are cut off before the next append. A head or a journal that is
not one, truncated or altered is refused with :class:`CheckpointError`.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import msgpack

from synform.sim_world.checkpoint import CheckpointError

MAGIC = b"synform world checkpoint 1\n"
_DIGEST = 32
_LEN = 8


def pack(obj: dict[str, Any]) -> bytes:
    """Encode a chunk or a head."""
    return msgpack.packb(obj, use_bin_type=True)


def _unpack(body: bytes, what: str) -> object:
    try:
        return msgpack.unpackb(body, raw=False)
    except Exception as exc:  # msgpack raises several unrelated types
        raise CheckpointError(f"{what}: not msgpack ({type(exc).__name__})") from None


class CheckpointFiles:
    """The head at ``path`` and its journal ``path.with_suffix(".log")``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.journal = path.with_suffix(".log")
        self._journal_bytes = 0  # what the current head vouches for

    def write(self, chunk: bytes, head: bytes) -> int:
        """Append ``chunk`` to the journal, then replace the head; the bytes written."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        frame = len(chunk).to_bytes(_LEN, "big") + hashlib.sha256(chunk).digest() + chunk
        with self.journal.open("r+b" if self.journal.exists() else "wb") as fh:
            fh.truncate(self._journal_bytes)  # a chunk whose head never came
            fh.seek(self._journal_bytes)
            fh.write(frame)
        journal_bytes = self._journal_bytes + len(frame)
        rest = journal_bytes.to_bytes(_LEN, "big") + head
        data = MAGIC + hashlib.sha256(rest).digest() + rest
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, self.path)
        self._journal_bytes = journal_bytes
        return len(frame) + len(data)

    def read(self) -> tuple[object, list] | None:
        """(the head, the journal's chunks it vouches for); None if there is no head."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise CheckpointError(f"{self.path}: unreadable ({exc.strerror})") from None
        if not data.startswith(MAGIC):
            raise CheckpointError(f"{self.path}: not a world checkpoint")
        digest, rest = data[len(MAGIC) : len(MAGIC) + _DIGEST], data[len(MAGIC) + _DIGEST :]
        if len(rest) < _LEN or hashlib.sha256(rest).digest() != digest:
            raise CheckpointError(f"{self.path}: corrupt (its digest does not match)")
        journal_bytes = int.from_bytes(rest[:_LEN], "big")
        head = _unpack(rest[_LEN:], str(self.path))
        chunks = self._chunks(journal_bytes)
        self._journal_bytes = journal_bytes
        return head, chunks

    def _chunks(self, journal_bytes: int) -> list:
        try:
            with self.journal.open("rb") as fh:
                data = fh.read(journal_bytes)
        except FileNotFoundError:
            data = b""
        except OSError as exc:
            raise CheckpointError(f"{self.journal}: unreadable ({exc.strerror})") from None
        if len(data) < journal_bytes:
            raise CheckpointError(
                f"{self.journal}: {len(data)} bytes, its head vouches for {journal_bytes}"
            )
        chunks, at = [], 0
        while at < len(data):
            n = int.from_bytes(data[at : at + _LEN], "big")
            digest = data[at + _LEN : at + _LEN + _DIGEST]
            body = data[at + _LEN + _DIGEST : at + _LEN + _DIGEST + n]
            if len(body) < n or hashlib.sha256(body).digest() != digest:
                raise CheckpointError(f"{self.journal}: chunk {len(chunks)} is corrupt")
            chunks.append(_unpack(body, f"{self.journal}: chunk {len(chunks)}"))
            at += _LEN + _DIGEST + n
        return chunks

    def remove(self) -> None:
        """The run is complete, or a new one starts: nothing to resume."""
        self.path.unlink(missing_ok=True)
        self.journal.unlink(missing_ok=True)
        self._journal_bytes = 0
