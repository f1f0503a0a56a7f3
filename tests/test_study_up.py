"""``shell = "up"``: a study's cells run by ``synform up``, one at a time, in real time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from synform.study.compare import run_compare

pytestmark = pytest.mark.realtime

PAIR = """
name = "pair"
duration_s = 4.0
period_s = 0.1
[network]
delay = { dist = "constant", delay_s = 0.0 }
[robots.leader]
reference = { v_mps = 0.5, w_radps = 0.0 }
[robots.f1]
leader = "leader"
rho_m = 1.0
phi_deg = 0.0
pose = { x_m = -1.5 }
delay_mode = "none"
"""

STUDY = """
name = "up_pair"
shell = "up"
scenarios = ["pair.toml"]
seeds = 2
metrics = ["max_abs_v", "ticks"]
[[variants]]
name = "mpc"
"""


def test_a_study_runs_its_cells_through_up(tmp_path: Path) -> None:
    (tmp_path / "pair.toml").write_text(PAIR)
    (tmp_path / "study.toml").write_text(STUDY)
    res = run_compare(tmp_path / "study.toml", tmp_path / "out", jobs=2)
    (comp,) = res["comparisons"]
    assert [c["status"] for c in comp["cells"]] == ["ok", "ok"], comp["cells"]
    for c in comp["cells"]:
        assert c["replay"].startswith("synform up ")
        rec = json.loads((tmp_path / "out" / "cells" / f"{c['key']}.json").read_text())
        assert (rec["metrics"]["shell"], rec["metrics"]["seed"]) == ("up", c["seed"])
        assert "series" not in rec
        assert c["values"]["ticks.max"] > 0
    assert comp["aggregates"]["pair.toml"]["mpc"]["max_abs_v.max"]["n"] == 2
    assert (tmp_path / "out" / "index.html").exists()
