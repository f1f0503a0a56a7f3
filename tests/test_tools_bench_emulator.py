"""`synform bench emulator` on a tiny size: valid JSON with every figure (not judged)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.realtime  # real emulator routers, and what arrives within a window
LIGHT = True  # a router or two and the benchmark's own process, no fleet: no lane (conftest)


@pytest.mark.parametrize("shards", [1, 2])
def test_bench_emulator_writes_json(tmp_path: Path, shards: int) -> None:
    out = tmp_path / "e.json"
    res = subprocess.run(
        [sys.executable, "-m", "synform", "bench", "emulator", "--rate", "500", "--duration",
         "0.3", "--shards", str(shards), "--json", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    got = json.loads(out.read_text())
    (sched,), (router,), (relay,) = got["scheduler"], got["router"], got["relay"]
    assert sched["rate_hz"] == router["rate_hz"] == 500.0
    assert sched["delivered"] == router["sent"] == 150
    assert router["received"] == 150 and router["refused"] == 0
    assert router["delivery_error_ms"]["n"] == 150
    assert {"p50_ms", "p99_ms", "max_ms"} <= set(router["end_to_end_error_ms"])
    assert sched["delivery_error_ms"]["p99"] is not None
    assert router["shards"] == shards  # with 2: 250 msg/s on each shard's own link
    # The first second is all of this 0.3 s run; the bare relay beside it (the floor).
    first = router["end_to_end_error_ms_first_second"]
    assert first["n"] == 150 and router["end_to_end_error_ms_after_first_second"] is None
    assert relay["sent"] == relay["received"] == 150
    assert relay["end_to_end_error_ms_first_second"]["n"] == 150
    if shards > 1:
        assert sorted(router["per_shard"]) == ["1/2", "2/2"]
