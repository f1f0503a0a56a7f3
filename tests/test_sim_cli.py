"""`synform sim` as a user runs it: files written, contract honoured, clean errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROBOT_KEYS = {
    "leader",
    "controller",
    "delay_mode",
    "settle_time_s",
    "steady_rms_m",
    "final_error_m",
    "max_error_after_settle_m",
    "max_abs_dv_dt",
    "max_abs_dw_dt",
    "max_abs_v",
    "max_abs_w",
    "sync_time_s",
    "syn_points",
    "buffer_misses",
    "solve_ms_p50",
    "solve_ms_p99",
    "deadline_misses",
}


def synform(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "synform", *args], capture_output=True, text=True, timeout=120
    )


def test_sim_writes_the_metrics_contract_and_a_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = synform(
        "sim",
        "paper_4_3",
        "--duration",
        "8",
        "--json",
        str(tmp_path / "m.json"),
        "--out",
        str(out),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["shell"] == "sim" and m["scenario"] == "paper_4_3" and m["duration_s"] == 8.0
    assert set(m["robots"]) == {"leader", "f1", "f2", "f3", "f4"}
    for r in m["robots"].values():
        assert set(r) >= ROBOT_KEYS
    assert json.loads((out / "metrics.json").read_text()) == m
    header = (out / "ticks" / "f1.csv").read_text().splitlines()[0]
    assert header.startswith("robot,step,t_true_s,t_local_s,x,y,theta")
    assert len((out / "world.csv").read_text().splitlines()) == 8 * 10 + 2
    plans = (out / "plans" / "f1.csv").read_text().splitlines()
    assert plans[0] == "t_true_s,t_local_s,seq,k,x,y,theta,v,w"
    ticks = len((out / "ticks" / "f1.csv").read_text().splitlines()) - 1
    assert sum(1 for line in plans[1:] if line.split(",")[3] == "0") == ticks  # one per tick
    assert "f1" in res.stdout and "settle" in res.stdout


def test_bad_scenario_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        "[robots.leader]\nreference = { v_mps = 1.0, w_radps = 0.0 }\n"
        "[robots.f1]\nleader = 'leader'\nrho_m = 1.0\nphi_deg = 30.0\nwings = 2\n"
    )
    res = synform("sim", str(bad))
    assert res.returncode == 2
    assert "robots.f1.wings" in res.stderr and "Traceback" not in res.stderr
    res = synform("sim", "paper_4_3", "--set", "network.dmin_s=5")
    assert res.returncode == 2 and "dmin_s" in res.stderr
