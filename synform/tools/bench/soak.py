"""``synform bench soak``: a long run of ``synform up --chaos`` and what it survived.

The plan's faults (default ``configs/chaos/soak.toml``, one 150 s round) are repeated every
``round_s`` over the whole duration; the run is a real ``synform up`` (every process, a
real router on loopback). The result: whether the run ended cleanly, and per fault kind
how many were injected, how many the formation recovered from and the recovery times.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np

from synform.scenario.chaos_plan import ChaosPlan, load_plan
from synform.scenario.schema import Scenario

ROUND_S = 150.0


def default_plan() -> Path:
    return Path(str(resources.files("synform.configs") / "chaos" / "soak.toml"))


def repeated(plan: ChaosPlan, duration_s: float, round_s: float = ROUND_S) -> dict:
    """The plan's faults every ``round_s`` while they start before ``duration_s``."""
    faults = []
    for k in range(int(duration_s // round_s) + 1):
        for f in plan.fault:
            at_s = f.at_s + k * round_s
            if at_s < duration_s:
                faults.append({**f.model_dump(), "at_s": at_s})
    return {"seed": plan.seed, "hold_s": plan.hold_s, "fault": faults}


def _toml(plan: dict) -> str:
    lines = [f"seed = {plan['seed']}", f"hold_s = {plan['hold_s']!r}"]
    for f in plan["fault"]:
        lines.append("[[fault]]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in f.items() if v is not None]
    return "\n".join(lines) + "\n"


def summarize(metrics: dict) -> dict:
    """Per fault kind (``kill:<target>`` for kills): injected, recovered, recovery times."""
    by: dict[str, list[dict]] = {}
    for f in metrics.get("chaos", []):
        name = f"kill:{f['target']}" if f["fault"] == "kill" else f["fault"]
        by.setdefault(name, []).append(f)
    out = {}
    for name, fs in sorted(by.items()):
        rec = [f["recovery_s"] for f in fs if f["recovery_s"] is not None]
        peaks = [f["peak_error_m"] for f in fs if f["peak_error_m"] is not None]
        out[name] = {
            "injected": len(fs),
            "recovered": len(rec),
            "recovery_s_p50": float(np.median(rec)) if rec else None,
            "recovery_s_max": max(rec) if rec else None,
            "peak_error_m_max": max(peaks) if peaks else None,
        }
    return out


def run(scn_name: str, scn: Scenario, plan_path: Path, duration_s: float, endpoint: str) -> dict:
    plan = load_plan(plan_path, scn.model_copy(update={"duration_s": ROUND_S}))
    full = repeated(plan, duration_s)
    with tempfile.TemporaryDirectory(prefix="synform-soak-") as tmp:
        plan_file = Path(tmp) / "plan.toml"
        plan_file.write_text(_toml(full))
        load_plan(plan_file, scn.model_copy(update={"duration_s": duration_s}))
        m_path = Path(tmp) / "m.json"
        cmd = [sys.executable, "-m", "synform.cli.main", "up", scn_name,
               "--duration", repr(duration_s), "--chaos", str(plan_file), "--listen", endpoint,
               "--json", str(m_path), "--out", str(Path(tmp) / "run"), "--quiet"]  # fmt: skip
        t0 = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s + 600)
        wall_s = time.monotonic() - t0
        metrics = json.loads(m_path.read_text()) if m_path.exists() else {}
        tracebacks = sum(
            log.read_text(errors="replace").count("Traceback")
            for log in (Path(tmp) / "run" / "logs").glob("*.log")
        )
    robots = metrics.get("robots", {})
    drops = dict(metrics.get("runtime", {}).get("world", {}).get("drops", {}))
    return {
        "scenario": scn.name,
        "duration_s": duration_s,
        "wall_s": wall_s,
        "survived": proc.returncode == 0,
        "up_exit_code": proc.returncode,
        "tracebacks_in_logs": tracebacks,
        "faults_injected": len(metrics.get("chaos", [])),
        "faults_recovered": sum(1 for f in metrics.get("chaos", []) if f["recovery_s"] is not None),
        "by_fault": summarize(metrics),
        "final_error_m": {r: v["final_error_m"] for r, v in robots.items() if v["leader"]},
        "brake_ticks": {r: v["brake_ticks"] for r, v in robots.items()},
        "world_drops": drops,
        "agent_drops": {
            r: {
                k: n
                for k, n in v["counters"].items()
                if k in ("decode_errors", "pose_timeouts", "clock_fault_malformed")
            }
            for r, v in robots.items()
        },
        "faults": metrics.get("chaos", []),
        "stderr_tail": proc.stderr.splitlines()[-5:] if proc.returncode else [],
    }
