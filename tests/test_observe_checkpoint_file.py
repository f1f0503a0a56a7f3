"""The checkpoint files (``synform.observe.checkpoint_file``): the head replaced whole, the
journal appended, a chunk whose head never came cut off, and damage refused naming the
file, never read as a checkpoint."""

from __future__ import annotations

from pathlib import Path

import pytest

from synform.observe.checkpoint_file import CheckpointFiles, pack
from synform.sim_world.checkpoint import CheckpointError

CHUNKS = [{"events": [{"event": "run_start"}]}, {"t": [0.1, float("nan")]}, {"t": []}]


def _written(tmp_path: Path, n: int = 3) -> CheckpointFiles:
    files = CheckpointFiles(tmp_path / "run" / "checkpoint.bin")
    for k in range(n):
        files.write(pack(CHUNKS[k]), pack({"head": k}))
    return files


def test_the_head_is_replaced_whole_and_vouches_for_the_journal(tmp_path: Path) -> None:
    files = CheckpointFiles(tmp_path / "run" / "checkpoint.bin")
    assert files.read() is None  # none yet: a new run
    files = _written(tmp_path)
    head, chunks = CheckpointFiles(files.path).read()
    assert head == {"head": 2} and repr(chunks) == repr(CHUNKS)
    names = sorted(p.name for p in files.path.parent.iterdir())
    assert names == ["checkpoint.bin", "checkpoint.log"]  # no temporary file left
    files.remove()
    assert list(files.path.parent.iterdir()) == []
    files.remove()  # already gone: fine


def test_a_chunk_whose_head_never_came_is_cut_off(tmp_path: Path) -> None:
    files = _written(tmp_path, 2)
    with files.journal.open("ab") as fh:  # killed between appending and the head
        fh.write(b"\x00\x00\x00\x00\x00\x00\x01\x00 half a frame")
    resumed = CheckpointFiles(files.path)
    head, chunks = resumed.read()
    assert head == {"head": 1} and len(chunks) == 2
    resumed.write(pack(CHUNKS[2]), pack({"head": 2}))  # goes on after the whole chunks
    head, chunks = CheckpointFiles(files.path).read()
    assert head == {"head": 2} and repr(chunks) == repr(CHUNKS)


def _flip_last(b: bytes) -> bytes:
    return b[:-1] + bytes([b[-1] ^ 1])


@pytest.mark.parametrize(
    ("part", "damage", "says"),
    [
        ("head", lambda b: b[: len(b) // 2], "checkpoint.bin: corrupt"),
        ("head", _flip_last, "checkpoint.bin: corrupt"),
        ("head", lambda b: b"PK\x03\x04" + b, "checkpoint.bin: not a world checkpoint"),
        ("head", lambda b: b"", "checkpoint.bin: not a world checkpoint"),
        ("journal", _flip_last, "checkpoint.log: chunk 2 is corrupt"),
        ("journal", lambda b: b[:10], "checkpoint.log: 10 bytes, its head vouches for"),
    ],
)
def test_damage_is_refused_naming_the_file(tmp_path: Path, part: str, damage, says) -> None:
    files = _written(tmp_path)
    path = files.path if part == "head" else files.journal
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CheckpointError, match=says):
        CheckpointFiles(files.path).read()
