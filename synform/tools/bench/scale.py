"""``synform bench scale``: a generated tree formation of N robots through ``synform up``.

The scenario comes from ``synform.formation_gen``; the solver cache is filled first (so no
process compiles at start), then ``synform up`` runs it as N + 2 real processes over a real
router on loopback. While it runs, every process's CPU time and memory are read from
``/proc`` twice (after start-up and shortly before the end), and the machine's CPU use
over the same window from ``/proc/stat``; at the end the world's metrics JSON gives
deadline misses, loop jitter, formation errors and the emulator's per-link counters.

The formation *held* when every follower settled (its ground-truth formation error stays
below the scenario's ``settle_threshold_m``, 0.2 m, to the end of the run). Every result
also says whether the run was valid (docs/validity.md) and, in ``verdict``, one line:
"held", or "not held, invalid because …". A fleet too big for the machine is a result
(exit 0), not a crash: a run whose ``up`` failed before the world's metrics is "not held,
invalid because synform up failed: …" with the tail of its log.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from synform import assembly
from synform.runtime.capacity import cores_needed, usable_cores
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import scenario_from_dict
from synform.sim_world.validity import verdict_line
from synform.tools import formation_gen

UP_READY = "all processes up ("
SAMPLE_AFTER_START_S = 2.0  # let every loop reach its pace before the first /proc reading
SAMPLE_BEFORE_END_S = 1.0
# formation_held: the states delivered, of those due (delays leave the last ones in flight)
LINKS_CARRIED_MIN = 0.9
_TICK_HZ = os.sysconf("SC_CLK_TCK")


def _proc_sample(pid: int) -> dict[str, float] | None:
    """CPU seconds and memory (RSS, PSS in MB) of one live process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        mem = {}
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            key, _, rest = line.partition(":")
            if key in ("Rss", "Pss"):
                mem[key] = int(rest.split()[0]) / 1024.0
    except OSError:
        return None
    cpu_s = (int(stat[11]) + int(stat[12])) / _TICK_HZ  # utime + stime
    return {"cpu_s": cpu_s, "rss_mb": mem.get("Rss", 0.0), "pss_mb": mem.get("Pss", 0.0)}


def _machine_busy() -> tuple[float, float]:
    """(busy, total) CPU jiffies of the whole machine."""
    vals = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = vals[3] + vals[4]  # idle + iowait
    return float(sum(vals) - idle), float(sum(vals))


def _children(parent: int) -> dict[str, int]:
    """``up``'s children by name (``emulator``, ``world``, robot ids) -> pid."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) != parent:
                continue
            argv = (d / "cmdline").read_bytes().decode().split("\0")
        except (OSError, ValueError, IndexError):
            continue
        cmd = argv[argv.index("synform.cli.main") + 1] if "synform.cli.main" in argv else ""
        name = argv[argv.index("--robot") + 1] if "--robot" in argv else cmd
        if name:
            out[name] = int(d.name)
    return out


class _Watcher:
    """Reads ``up``'s stderr: when every process is up, and their pids."""

    def __init__(self, popen: subprocess.Popen) -> None:
        self.ready_at: float | None = None
        self.tail: list[str] = []
        self.ready = threading.Event()
        self._thread = threading.Thread(target=self._read, args=(popen,), daemon=True)
        self._thread.start()

    def _read(self, popen: subprocess.Popen) -> None:
        assert popen.stderr is not None
        for line in popen.stderr:
            self.tail = [*self.tail[-19:], line.rstrip()]
            if UP_READY in line and self.ready_at is None:
                self.ready_at = time.monotonic()
                self.ready.set()

    def join(self) -> None:
        self._thread.join(timeout=5.0)


def _snapshot(pids: dict[str, int]) -> tuple[float, tuple[float, float], dict[str, dict]]:
    t = time.monotonic()
    busy = _machine_busy()
    return t, busy, {n: s for n, p in pids.items() if (s := _proc_sample(p)) is not None}


def _usage(first: tuple, last: tuple, agents: list[str], period_s: float) -> dict:
    """CPU % and memory per process between two snapshots; an agent's CPU also per tick
    (one sampling period), the world's and the emulator's also per robot."""
    (t0, m0, s0), (t1, m1, s1) = first, last
    span_s = t1 - t0
    per = {}
    for name, b in s1.items():
        a = s0.get(name)
        if a is not None and span_s > 0:
            per[name] = {
                "cpu_pct": 100.0 * (b["cpu_s"] - a["cpu_s"]) / span_s,
                "rss_mb": b["rss_mb"],
                "pss_mb": b["pss_mb"],
            }
    ag = [per[a] for a in agents if a in per]

    def stats(key: str, scale: float = 1.0) -> dict[str, float | None]:
        v = scale * np.array([p[key] for p in ag])
        if v.size == 0:
            return {"median": None, "mean": None, "max": None}
        return {"median": float(np.median(v)), "mean": float(v.mean()), "max": float(v.max())}

    def per_robot(name: str) -> float | None:
        return per[name]["cpu_pct"] / len(agents) if name in per and agents else None

    busy = m1[0] - m0[0]
    total = m1[1] - m0[1]
    ncpu = os.cpu_count() or 1
    return {
        "window_s": span_s,
        "agent_cpu_pct": stats("cpu_pct"),
        "agent_tick_cpu_ms": stats("cpu_pct", 10.0 * period_s),  # % of a core × δ
        "agent_rss_mb": stats("rss_mb"),
        "agent_pss_mb": stats("pss_mb"),
        "agents_cpu_pct_total": float(sum(p["cpu_pct"] for p in ag)),
        "world": per.get("world"),
        "emulator": per.get("emulator"),
        "world_cpu_pct_per_robot": per_robot("world"),
        "emulator_cpu_pct_per_robot": per_robot("emulator"),
        "agents_each": {a: per[a] for a in agents if a in per},
        "up": per.get("up"),
        "total_pss_mb": float(sum(p["pss_mb"] for p in per.values())),
        # Machine-wide, including whatever else ran beside the bench.
        "machine_cpu_pct": 100.0 * ncpu * busy / total if total > 0 else None,
        "machine_cpus": ncpu,
    }


def summarize_run(metrics: dict, n_agents: int) -> dict:
    """The runtime and formation numbers of one ``up`` run's metrics JSON."""
    robots, runtime = metrics["robots"], metrics["runtime"]
    # Those whose agent reported telemetry (docs/metrics.md: only they carry the loop's keys).
    agents = [r for r in robots if "deadline_misses" in runtime.get(r, {})]
    ticks = sum(robots[r]["ticks"] for r in robots)
    misses = sum(runtime[r]["deadline_misses"] for r in agents)
    p99 = [runtime[r]["loop_jitter_ms"]["p99"] for r in agents]
    tick_p99 = [runtime[r]["tick_ms"]["p99"] for r in agents]
    rtt_p99 = [runtime[r]["pose_rtt_ms"]["p99"] for r in agents if runtime[r]["pose_rtt_ms"]["p99"]]
    followers = {r: m for r, m in robots.items() if m["leader"] is not None}
    steady = [m["steady_rms_m"] for m in followers.values() if m["steady_rms_m"] is not None]
    final = [m["final_error_m"] for m in followers.values() if m["final_error_m"] is not None]
    em = runtime.get("emulator") or {}
    delivered = sum(c.get("delivered", 0) for c in (metrics.get("links") or {}).values())
    duration_s = metrics["duration_s"]
    pose_timeouts = sum(robots[r]["counters"].get("pose_timeouts", 0) for r in robots)
    pose_queries = sum(robots[r]["counters"].get("pose_queries", 0) for r in robots)
    periods = duration_s / metrics["period_s"]
    due = len(followers) * periods  # one state per link and period
    carried = delivered / due if due else None
    silent = sorted(set(robots) - set(agents))
    held = (
        bool(metrics["all_settled"])
        and not silent
        and (carried is None or carried >= LINKS_CARRIED_MIN)
    )
    validity = metrics.get("validity")
    return {
        "verdict": _verdict(held, validity, n_agents),
        "valid": None if validity is None else validity["valid"],
        "validity": validity,
        "agents_reporting": len(agents),
        "agents_silent": silent,
        "ticks": ticks,
        "expected_ticks": int(n_agents * periods),
        "deadline_misses": misses,
        "deadline_miss_rate": misses / ticks if ticks else None,
        "skipped_ticks": sum(runtime[r]["skipped_ticks"] for r in agents),
        "pose_timeouts": pose_timeouts,
        # Instants without a pose in time: no core tick, the previous command stays applied.
        "pose_timeout_rate": pose_timeouts / (ticks + pose_timeouts) if ticks else None,
        # Instants whose pose the world had not delivered ahead: the agent queried it.
        "pose_queries": pose_queries,
        "pose_query_rate": pose_queries / (ticks + pose_timeouts) if ticks else None,
        "jitter_ms_p99": max(p99) if p99 else None,  # the worst agent's p99
        "jitter_ms_p99_median_agent": float(np.median(p99)) if p99 else None,
        "tick_ms_p99": max(tick_p99) if tick_p99 else None,
        "pose_rtt_ms_p99": max(rtt_p99) if rtt_p99 else None,
        "emulator_msgs_per_s": delivered / duration_s,
        # Of the states due over the run, one per formation link and period, those delivered.
        "link_delivery_rate": carried,
        "emulator_delivery_error_ms": em.get("delivery_error_ms"),
        "world_cpu_pct": runtime["world"]["cpu_pct"],
        # Its checkpoints, once a second: lock held (wall) and CPU ms, bytes (docs/reliability.md).
        "world_checkpoints": runtime["world"].get("checkpoints"),
        # A formation whose agents did not all report, or whose links did not carry their
        # states, is not shown to hold: robots that never moved sit in their start slots,
        # settled, and a fleet still starting up looks the same.
        "formation_held": held,
        "formation_settle_time_s": metrics["formation_settle_time_s"],
        "formation_error_steady_rms_m_max": max(steady) if steady else None,
        "formation_error_final_m_max": max(final) if final else None,
        "settle_threshold_m": metrics["settle_threshold_m"],
        # SIGTERM to exit per role, after the run (``synform up``'s teardown).
        "stop_s": metrics["teardown"]["roles"],
    }


def _verdict(held: bool, validity: dict | None, n_agents: int) -> str:
    """``held`` (and whether validly), or ``not held, invalid because …``."""
    if validity is None:
        return "held" if held else "not held"
    if validity["valid"]:
        return f"{'held' if held else 'not held'}, valid"
    because = verdict_line(validity, n_agents).split(": ", 1)[-1]
    return f"{'held' if held else 'not held'}, invalid because {because}"


def _failed(rc: int | None, tail: list[str]) -> dict:
    """The summary of a run whose world wrote no metrics (``up`` failed first)."""
    last = next((line for line in reversed(tail) if line.strip()), "no output")
    return {
        "verdict": f"not held, invalid because synform up failed (exit {rc}): {last.strip()}",
        "valid": False,
        "validity": None,
        "formation_held": False,
    }


def run(
    n_agents: int,
    duration_s: float = 60.0,
    branching: int = 2,
    spacing_m: float = 2.0,
    start_timeout_s: float = 300.0,
    progress: Callable[[str], None] | None = None,
    period_s: float | None = None,
) -> dict:
    """One run of the tree of ``n_agents`` (at ``period_s``, default the generator's)."""
    say = progress or (lambda _: None)
    raw = formation_gen.tree_scenario(n_agents, branching, spacing_m, duration_s)
    if period_s is not None:  # the links' whole-period delays stay within the bound told
        steps = raw["network"]["delay"]["max_steps"]
        raw["period_s"], raw["network"]["dmax_s"] = period_s, steps * period_s
    scn = scenario_from_dict(raw)  # the generator's output is validated like a file
    load = Path("/proc/loadavg").read_text().split()[:3]
    say("solver cache")
    t0 = time.perf_counter()
    backend = assembly.prebuild_solver(scn)
    prebuild_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="synform-bench-scale-") as tmp:
        path = Path(tmp) / f"{raw['name']}.toml"
        path.write_text(formation_gen.to_toml(raw))
        metrics_path = Path(tmp) / "metrics.json"
        args = [sys.executable, "-m", "synform.cli.main", "up", str(path), "--quiet",
                "--listen", free_endpoint(), "--json", str(metrics_path),
                "--start-timeout", str(start_timeout_s)]  # fmt: skip
        say(f"starting {n_agents} agents")
        started = time.monotonic()
        popen = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        watcher = _Watcher(popen)
        first = last = None
        try:
            while not watcher.ready.wait(0.2):
                if popen.poll() is not None:
                    break
            if watcher.ready.is_set():
                pids = {**_children(popen.pid), "up": popen.pid}
                say(f"running {duration_s:g} s")
                assert watcher.ready_at is not None
                end = watcher.ready_at + duration_s
                time.sleep(max(0.0, watcher.ready_at + SAMPLE_AFTER_START_S - time.monotonic()))
                first = _snapshot(pids)
                time.sleep(max(0.0, end - SAMPLE_BEFORE_END_S - time.monotonic()))
                last = _snapshot(pids)
            rc = popen.wait(timeout=start_timeout_s + duration_s + 60.0)
        finally:
            if popen.poll() is None:
                popen.terminate()
                popen.wait(timeout=30.0)
            watcher.join()
        wall_s = time.monotonic() - started
        tail = watcher.tail[-8:]
        # A run the world finished counts; one that failed before is a result too.
        metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else None
    agents = list(scn.robots)
    depth = max(len(scn.chain(r)) for r in agents)
    rhos = [r.rho_m for r in scn.robots.values() if r.rho_m is not None]
    return {
        "agents": n_agents,
        "duration_s": duration_s,
        "branching": branching,
        "tree_depth": depth,
        "rho_m_max": max(rhos) if rhos else None,
        "links": len(scn.links),
        "cores_needed": cores_needed(n_agents, scn.period_s),  # before the run, estimated
        "usable_cores": usable_cores(),
        **(summarize_run(metrics, n_agents) if metrics is not None else _failed(rc, tail)),
        "startup_s": None if watcher.ready_at is None else watcher.ready_at - started,
        "wall_s": wall_s,
        "up_exit_code": rc,  # non-zero: a process failed beside the world's finished run
        "up_stderr_tail": tail if rc != 0 else [],
        "solver": backend,
        "solver_prebuild_s": prebuild_s,
        "usage": _usage(first, last, agents, scn.period_s) if first and last else None,
        "machine_load_before": [float(v) for v in load],
    }


def run_repeated(
    n_runs: int, n_agents: int, progress: Callable[[str], None] | None = None, **kwargs: Any
) -> dict:
    """:func:`run` ``n_runs`` times back to back: every run's result under ``runs``, and
    ``held_runs`` (how many held), the worst miss and timeout rates, the fewest links
    carried and the median agent's CPU per tick of each run."""
    say = progress or (lambda _: None)
    runs = []
    for i in range(n_runs):
        runs.append(run(n_agents, progress=lambda s, i=i: say(f"run {i + 1}/{n_runs}: {s}"),
                        **kwargs))  # fmt: skip

    def worst(key: str, pick: Callable[[list], Any]) -> Any:
        vals = [r[key] for r in runs if r.get(key) is not None]
        return pick(vals) if vals else None

    return {
        "agents": n_agents,
        "runs_n": n_runs,
        "held_runs": sum(bool(r["formation_held"]) for r in runs),
        "valid_runs": sum(bool(r["valid"]) for r in runs),
        "verdicts": [r["verdict"] for r in runs],
        "deadline_miss_rate_max": worst("deadline_miss_rate", max),
        "pose_timeout_rate_max": worst("pose_timeout_rate", max),
        "link_delivery_rate_min": worst("link_delivery_rate", min),
        "agent_tick_cpu_ms_median": [
            (r["usage"] or {}).get("agent_tick_cpu_ms", {}).get("median") for r in runs
        ],
        "runs": runs,
    }
