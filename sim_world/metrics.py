"""Run metrics from ground truth (docs/metrics.md): one definition for sim, up, report and bench.

* formation error of follower i: distance from its true position to the eq. 5 slot
  computed from its leader's true pose at the same true time;
* chain error: distance to its slot composed down the tree from the root's true pose
  (eq. 5 applied link by link to the slots, not to the robots), so errors that add up
  along a chain show;
* settle time: first time after which that error stays below the threshold to the end;
* steady-state error: RMS over the last ``steady_window_s``;
* largest error after first settling: from the first sample below the threshold on;
* smoothness: largest ``|Δv|/δ`` and ``|Δω|/δ`` between the commands of consecutive
  sampling instants of one run of the agent (the first one measured from rest); never
  across a gap (skipped or blind instants, an outage) or a restart, where the robot's
  velocity in between is not the last command's;
* measurement error (with pose noise only): RMS of measured − true position and heading
  over the ticks, the noise the robot's controller saw;
* sync: the start of a sustained alignment, ``|phase error| < δ`` (the leader state used
  was predicted for a true time less than one period away from now) at every instant for
  ``SUSTAIN_S``, or from there to the end of the run; then the phase error's spread and
  maximum, and the misaligned stretches (outages) after it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np

from synform.sim_world.footprints import footprint_report
from synform.sim_world.records import TickRecord, WorldSamples
from synform.sim_world.run_spec import RunSpec

CHAIN = "chain_error_"  # the chain error's figures: the per-link ones, prefixed
# Modes that aim at the leader's state for now.
SYNC_MODES = ("buffer", "syn_point", "envelope", "none")


SUSTAIN_S = 5.0  # an alignment is sustained when it holds this long (or to the end)


def settle_time_s(t: np.ndarray, err: np.ndarray, threshold_m: float) -> float | None:
    """First sample time after which ``err`` stays below ``threshold_m``; None if never
    (or no samples)."""
    if err.size == 0:
        return None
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
    """RMS of ``err`` over the last ``window_s`` of the series; None without samples."""
    if err.size == 0:
        return None
    sel = err[t >= t[-1] - window_s]
    return float(np.sqrt(np.mean(sel**2)))


def sustained_start(t: np.ndarray, good: np.ndarray, sustain_s: float) -> int | None:
    """Index of the first sample that begins a run of ``good`` samples spanning at least
    ``sustain_s`` (first to last sample of the run), or lasting to the end; None if none."""
    start = None
    for i, g in enumerate(good):
        if not g:
            start = None
            continue
        if start is None:
            start = i
        if t[i] - t[start] >= sustain_s - 1e-9:
            return start
    return start  # a run that reached the end (None if the last sample is bad)


def longest_run_s(t: np.ndarray, bad: np.ndarray, period_s: float) -> tuple[float, int, bool]:
    """Longest run of ``bad`` samples (from its first to the next good one, or to one
    period past the last sample), how many runs there are, and whether the longest is
    open at the end."""
    best, runs, open_end, start = 0.0, 0, False, None
    for i, b in enumerate(bad):
        if b and start is None:
            start, runs = t[i], runs + 1
        elif not b and start is not None:
            best, start = max(best, float(t[i] - start)), None
    if start is not None:
        run = float(t[-1] - start) + period_s
        if run >= best:
            best, open_end = run, True
    return best, runs, open_end


def chain_errors_m(spec: RunSpec, samples: WorldSamples) -> dict[str, np.ndarray]:
    """Per follower, the distance to its slot composed from the root's true pose (eq. 5
    from slot to slot down the tree), on the ground-truth grid."""
    slots: dict[str, np.ndarray] = {}
    out: dict[str, np.ndarray] = {}
    for rid in spec.order():  # leaders before their followers
        poses = np.asarray(samples.poses.get(rid, ()), dtype=float).reshape(-1, 3)
        r = spec.robots[rid]
        if r.leader is None or r.leader not in slots:
            slots[rid] = poses
            continue
        lead = slots[r.leader]
        ang = r.phi_rad + lead[:, 2]
        slot = np.column_stack(
            (lead[:, 0] - r.rho_m * np.cos(ang), lead[:, 1] - r.rho_m * np.sin(ang), lead[:, 2])
        )
        slots[rid] = slot
        out[rid] = np.hypot(poses[:, 0] - slot[:, 0], poses[:, 1] - slot[:, 1])
    return out


def error_figures(
    t: np.ndarray, err: np.ndarray, spec: RunSpec, prefix: str = ""
) -> dict[str, float | None]:
    """The settle figures of one error series (keys prefixed for the chain error)."""
    th = spec.settle_threshold_m
    final = prefix + ("final_m" if prefix else "final_error_m")
    after = prefix + ("max_after_settle_m" if prefix else "max_error_after_settle_m")
    return {
        f"{prefix}settle_time_s": settle_time_s(t, err, th),
        f"{prefix}steady_rms_m": steady_rms_m(t, err, spec.steady_window_s),
        final: float(err[-1]) if err.size else None,
        after: max_error_after_settle_m(err, th),
    }


def sync_figures(ticks: Sequence[TickRecord], period_s: float) -> dict[str, float | int | None]:
    """Sync time (the start of a sustained alignment), then the phase error ≥ 10 s later
    and the outages after it (docs/metrics.md)."""
    out: dict[str, float | int | None] = {
        "sync_time_s": None,
        "sync_outages": None,
        "sync_max_outage_s": None,
    }
    t = np.array([k.t_true_s for k in ticks])
    phase = np.array([math.inf if k.phase_error_s is None else abs(k.phase_error_s) for k in ticks])
    start = sustained_start(t, phase < period_s, SUSTAIN_S)
    if start is None:
        return out
    out["sync_time_s"] = float(t[start])
    longest, runs, _ = longest_run_s(t[start:], phase[start:] >= period_s, period_s)
    out["sync_outages"], out["sync_max_outage_s"] = runs, longest
    late = phase[(t >= t[start] + 10.0) & np.isfinite(phase)].tolist()
    if late:
        for q in (50, 90):
            out[f"phase_error_ms_p{q}_after_10s"] = 1e3 * float(np.percentile(late, q))
        out["phase_error_ms_max_after_10s"] = 1e3 * max(late)
    return out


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
    chain: Mapping[str, np.ndarray] | None = None,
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
        **error_figures(np.array([]), np.array([]), spec),
        **error_figures(np.array([]), np.array([]), spec, CHAIN),
        "max_abs_dv_dt": dv_dt,
        "max_abs_dw_dt": dw_dt,
        "max_abs_v": float(np.max(np.abs(v))),
        "max_abs_w": float(np.max(np.abs(w))),
        "sync_time_s": None,
        "sync_outages": None,
        "sync_max_outage_s": None,
        "syn_points": int(counters.get("syn_points", 0)),
        # Instants whose envelope claim the truth was outside of (the sim checks; None where
        # no shell did).
        "envelope_bound_violations": counters.get("envelope_bound_violations"),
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
        out.update(error_figures(t, np.asarray(samples.formation_error_m[rid]), spec))
        if chain is not None and rid in chain:
            out.update(error_figures(t, chain[rid], spec, CHAIN))
        if r.delay_mode in SYNC_MODES:
            out.update(sync_figures(ticks, period))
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
    chain = chain_errors_m(spec, samples)
    robots = {
        rid: robot_metrics(
            spec,
            rid,
            ticks.get(rid, ()),
            samples,
            counters.get(rid, {}),
            (deadline_misses or {}).get(rid, 0),
            chain,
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
