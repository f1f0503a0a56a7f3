"""`synform up --emulators 2 --chaos`: one emulator shard killed (SIGKILL) and restarted
mid-run. paper_4_3_envelope over two shards: the leader, f1 and f3 on shard 1 (which owns
leader->f1 and f1->f3), f2 and f4 on shard 2 (leader->f2, f2->f4;
``synform.assembly.shards``). Shard 2 is killed at 10 s and restarted 1 s later.

* The rest of the fleet never stops: f1 and f3, whose links shard 1 delays, are fresh
  (their leader's messages arrive) at every instant from the kill to the end, and every
  process but the killed shard keeps its pid.
* The killed shard's links resume: after its token is back, f2 and f4 control on fresh
  messages again, and the restarted shard's own counters show deliveries on both links.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from runtime_procs import synform

from synform.runtime.transport import free_endpoint

pytestmark = pytest.mark.realtime
LONG_RUN_S = 27  # about how long this module runs: the longest start first (conftest)

DURATION_S = 22.0
KILL_AT_S = 10.0
PLAN = f"""
hold_s = 3.0
[[fault]]
kind = "kill"
target = "emulator-2"
at_s = {KILL_AT_S}
down_s = 1.0
"""


def _ticks(run: Path, rid: str) -> list[dict]:
    with (run / "ticks" / f"{rid}.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_a_killed_shard_restarts_and_the_rest_of_the_fleet_never_stops(
    procs, tmp_path: Path
) -> None:
    plan, run = tmp_path / "plan.toml", tmp_path / "run"
    plan.write_text(PLAN)
    up = procs.start(
        synform("up", "paper_4_3_envelope", "--emulators", "2", "--chaos", str(plan),
                "--duration", str(DURATION_S), "--listen", free_endpoint(),
                "--json", str(tmp_path / "m.json"), "--out", str(run), "--quiet")
    )  # fmt: skip
    _, err = up.communicate(timeout=180)
    assert up.returncode == 0, err
    assert procs.leftovers() == []
    for log in (run / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
    m = json.loads((tmp_path / "m.json").read_text())
    (f,) = m["chaos"]
    assert (f["fault"], f["target"]) == ("kill", "emulator-2") and f["end_s"] is not None, f
    first = {line.split()[0]: int(line.split()[1]) for line in _pids(err)}
    assert {n: p for n, p in first.items() if n != "emulator-2"} == {
        n: p for n, p in m["processes"].items() if n != "emulator-2"
    }
    assert m["processes"]["emulator-2"] != first["emulator-2"]  # the restarted one
    for rid in ("f1", "f3"):  # shard 1's links: fresh through the outage
        during = [t for t in _ticks(run, rid) if float(t["t_true_s"]) >= KILL_AT_S]
        assert during and all(t["status"] == "fresh" for t in during), rid
    for rid in ("f2", "f4"):  # shard 2's links: back after the restart
        after = [t for t in _ticks(run, rid) if float(t["t_true_s"]) >= f["end_s"]]
        assert ("control", "fresh") in [(t["action"], t["status"]) for t in after], rid
    for link in ("leader->f2", "f2->f4"):
        assert m["links"][link]["delivered"] > 0, m["links"][link]


def _pids(err: str) -> list[str]:
    """``name pid`` pairs of up's "all processes up (...)" line."""
    line = next(x for x in err.splitlines() if "all processes up" in x)
    return line.split("(", 1)[1].rstrip(")").split(", ")
