"""The checkpoint file (``synform.observe.checkpoint_file``): atomic replacement, and a file
that is not a whole checkpoint refused naming why, never read as one."""

from __future__ import annotations

from pathlib import Path

import pytest

from synform.observe.checkpoint_file import read_checkpoint, remove_checkpoint, write_checkpoint
from synform.sim_world.checkpoint import CheckpointError

STATE = {"format": 1, "t": [0.1, 0.2, float("nan")], "events": [{"event": "run_start"}]}


def test_a_checkpoint_is_replaced_whole_and_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "run" / "checkpoint.bin"
    assert read_checkpoint(path) is None  # none yet: a new run
    write_checkpoint(path, {"format": 1, "t": []})
    n = write_checkpoint(path, STATE)
    assert n == path.stat().st_size
    back = read_checkpoint(path)
    assert repr(back) == repr(STATE)
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.bin"]  # no temp left
    remove_checkpoint(path)
    assert not path.exists()
    remove_checkpoint(path)  # already gone: fine


@pytest.mark.parametrize(
    ("damage", "says"),
    [
        (lambda b: b[: len(b) // 2], "corrupt"),  # truncated
        (lambda b: b[:-1] + bytes([b[-1] ^ 1]), "corrupt"),  # one bit flipped
        (lambda b: b"PK\x03\x04" + b, "not a world checkpoint"),
        (lambda b: b"", "not a world checkpoint"),
    ],
)
def test_a_damaged_checkpoint_is_refused_naming_the_file(tmp_path: Path, damage, says) -> None:
    path = tmp_path / "checkpoint.bin"
    write_checkpoint(path, STATE)
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CheckpointError, match=f"{path}: {says}"):
        read_checkpoint(path)
