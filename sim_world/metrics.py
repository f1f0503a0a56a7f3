"""Run metrics from ground truth (docs/metrics.md): one definition for sim, up, report and bench.

* formation error of follower i: distance from its true position to the eq. 5 slot
  computed from its leader's true pose at the same true time;
* settle time: first time after which that error stays below the threshold to the end;
* steady-state error: RMS over the last ``steady_window_s``;
* largest error after first settling: from the first sample below the threshold on;
* smoothness: largest ``|Δv|/δ`` and ``|Δω|/δ`` between the commands of consecutive
  sampling instants of one run of the agent (the first one measured from rest); never
  across a gap (skipped or blind instants, an outage) or a restart, where the robot's
  velocity in between is not the last command's;
* measurement error (with pose noise only): RMS of measured − true position and heading
  over the ticks, the noise the robot's controller saw;
* sync: first instant with ``|phase error| < δ`` -- the leader state used was predicted
  for a true time less than one period away from now.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np

from synform.sim_world.footprints import footprint_report
from synform.sim_world.records import TickRecord, WorldSamples
from synform.sim_world.run_spec import RunSpec

# Modes that aim at the leader's state for now.
SYNC_MODES = ("buffer", "syn_point", "envelope", "none")


def settle_time_s(t: np.ndarray, err: np.ndarray, threshold_m: float) -> float | None:
    """First sample time after which ``err`` stays below ``threshold_m``; None if never."""
    above = np.nonzero(err >= threshold_m)[0]
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return None if last == err.size - 1 else float(t[last + 1])


def max_error_after_settle_m(err: np.ndarray, threshold_m: float) -> float | None:
    """Largest error from the first sample below ``threshold_m`` on; None if never below."""
    below = np.nonzero(err < threshold_m)[0]
    return None if below.size == 0 else float(np.max(err[below[0] :]))


def steady_rms_m(t: np.ndarray, err: np.ndarray, window_s: float) -> float | None:
    sel = err[t >= t[-1] - window_s]
    return float(np.sqrt(np.mean(sel**2))) if sel.size else None


def _max_rate(ticks: Sequence[TickRecord], period_s: float) -> tuple[float, float]:
    """Largest ``|Δv|/δ`` and ``|Δω|/δ`` between commands of consecutive steps."""
    dv = dw = 0.0
    if ticks:
        dv, dw = abs(ticks[0].v_cmd), abs(ticks[0].w_cmd)  # from rest
    for a, b in itertools.pairwise(ticks):
        if b.step == a.step + 1:
            dv, dw = max(dv, abs(b.v_cmd - a.v_cmd)), max(dw, abs(b.w_cmd - a.w_cmd))
    return dv / period_s, dw / period_s


def _percentile(values: Sequence[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def robot_metrics(
    spec: RunSpec,
    rid: str,
    ticks: Sequence[TickRecord],
    samples: WorldSamples,
    counters: Mapping[str, int],
    deadline_misses: int = 0,
) -> dict:
    r = spec.robots[rid]
    period = spec.period_s
    v = np.array([0.0] + [k.v_cmd for k in ticks])
    w = np.array([0.0] + [k.w_cmd for k in ticks])
    dv_dt, dw_dt = _max_rate(ticks, period)
    solve = [k.solve_ms for k in ticks if k.solve_ms is not None and math.isfinite(k.solve_ms)]
    out: dict = {
        "leader": r.leader,
        "controller": r.controller,
        "delay_mode": r.delay_mode,  # as configured (the root's has no leader to use it on)
        "settle_time_s": None,
        "steady_rms_m": None,
        "final_error_m": None,
        "max_error_after_settle_m": None,
        "max_abs_dv_dt": dv_dt,
        "max_abs_dw_dt": dw_dt,
        "max_abs_v": float(np.max(np.abs(v))),
        "max_abs_w": float(np.max(np.abs(w))),
        "sync_time_s": None,
        "syn_points": int(counters.get("syn_points", 0)),
        # Instants whose slot lacked its message: bridged (miss), not (stale), or past the
        # extrapolation budget (stopping).
        "buffer_misses": sum(int(counters.get(k, 0)) for k in ("miss", "stale", "stopping")),
        "solve_ms_p50": _percentile(solve, 50),
        "solve_ms_p99": _percentile(solve, 99),
        "deadline_misses": int(deadline_misses),
        "ticks": len(ticks),
        "brake_ticks": sum(1 for k in ticks if k.action == "brake"),
        # Commands its saturating motors clipped (0 with ideal actuators).
        "saturated_ticks": sum(
            1 for k in ticks if r.actuate((k.v_cmd, k.w_cmd)) != (k.v_cmd, k.w_cmd)
        ),
        "counters": {k: int(n) for k, n in sorted(counters.items())},
    }
    measured = [k for k in ticks if k.x_meas is not None]
    if measured:
        dxy = [(k.x_meas - k.x) ** 2 + (k.y_meas - k.y) ** 2 for k in measured]  # type: ignore[operator]
        dth = [math.remainder(k.theta_meas - k.theta, math.tau) ** 2 for k in measured]  # type: ignore[operator]
        out["pose_error_rms_m"] = math.sqrt(sum(dxy) / len(dxy))
        out["heading_error_rms_rad"] = math.sqrt(sum(dth) / len(dth))
    if r.leader is not None and rid in samples.formation_error_m:
        t = np.asarray(samples.t_s)
        err = np.asarray(samples.formation_error_m[rid])
        if err.size:
            out["settle_time_s"] = settle_time_s(t, err, spec.settle_threshold_m)
            out["steady_rms_m"] = steady_rms_m(t, err, spec.steady_window_s)
            out["final_error_m"] = float(err[-1])
            out["max_error_after_settle_m"] = max_error_after_settle_m(err, spec.settle_threshold_m)
        if r.delay_mode in SYNC_MODES:
            aligned = [
                k for k in ticks if k.phase_error_s is not None and abs(k.phase_error_s) < period
            ]
            if aligned:
                out["sync_time_s"] = aligned[0].t_true_s
                after = [
                    abs(k.phase_error_s)
                    for k in ticks
                    if k.t_true_s >= aligned[0].t_true_s + 10.0 and k.phase_error_s is not None
                ]
                for q in (50, 90):
                    pct = _percentile(after, q)
                    out[f"phase_error_ms_p{q}_after_10s"] = None if pct is None else 1e3 * pct
    return out


def run_metrics(
    spec: RunSpec,
    shell: str,
    seed: int,
    duration_s: float,
    ticks: Mapping[str, Sequence[TickRecord]],
    samples: WorldSamples,
    counters: Mapping[str, Mapping[str, int]],
    deadline_misses: Mapping[str, int] | None = None,
) -> dict:
    """The metrics JSON of ``docs/metrics.md``."""
    robots = {
        rid: robot_metrics(
            spec,
            rid,
            ticks.get(rid, ()),
            samples,
            counters.get(rid, {}),
            (deadline_misses or {}).get(rid, 0),
        )
        for rid in spec.robots
    }
    fp = footprint_report(
        samples.t_s,
        {rid: np.asarray(poses).reshape(-1, 3)[:, :2] for rid, poses in samples.poses.items()},
        {rid: r.radius_m for rid, r in spec.robots.items()},
        spec.obstacles,
    )
    for rid, m in robots.items():
        m["radius_m"] = spec.robots[rid].radius_m
        m["min_separation_m"] = fp.min_separation_m.get(rid)
        m["min_obstacle_clearance_m"] = fp.min_obstacle_clearance_m.get(rid)
    followers = [m for m in robots.values() if m["leader"] is not None]
    settles = [m["settle_time_s"] for m in followers]
    return {
        "scenario": spec.name,
        "shell": shell,
        "seed": seed,
        "duration_s": duration_s,
        "period_s": spec.period_s,
        "settle_threshold_m": spec.settle_threshold_m,
        "all_settled": all(s is not None for s in settles),
        "formation_settle_time_s": (
            max(settles) if settles and all(s is not None for s in settles) else None
        ),
        "collisions": len(fp.collision_events),
        "collision_events": fp.collision_events,
        "robots": robots,
    }
