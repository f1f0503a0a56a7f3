"""Monte Carlo study of leader -> follower synchronization (``synform study sync``).

Phase error depends only on when messages leave and arrive and on the sync strategy, not
on what they carry, so a trial drives the delay/sync core directly: no controller, no
world. Everything else is the sim shell's: the scenario schema, skewed clocks and first
tick phases, seeded link models, event order (deliveries before ticks at equal
nanoseconds) and the ground-truth phase error ``t − T_leader(seq + ahead)``; for a plain
two-robot scenario a trial reproduces ``simulate``'s ``phase_error_s`` tick by tick
(``tests/test_sim_study_sync.py``). Messages carry a constant trajectory of the right length.

Variants (each trial draws its clocks from ``seed``; every mode sees the same draws):

* ``steps``        whole-period delays, uniform in [D, D̄]·δ (the paper's setting);
* ``continuous``   delays uniform in [dmin_s, dmax_s];
* ``drift``        continuous, both clocks at ±100 ppm;
* ``clock_step``   drift, the follower's wall clock steps ±5 s at 10 s (its drift flips)
                   and the leader's at 15 s;
* ``offset_jump``  drift, the leader's seq timeline jumps once at 12 s: +5 s as a sender
                   whose seq follows a stepped wall clock (seq skips 5 s), −5 s as a sender
                   stalled 5 s whose counter then continues;
* ``violations``   continuous, 1 % of messages delayed beyond dmax_s by U(0, dmax − dmin).

Pure: no I/O, no wall clock; the same arguments give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from synform import assembly
from synform.agents.clock import SkewedClock, first_tick_mono
from synform.agents.delay import make_leader_source
from synform.messages import Received, StateMsg
from synform.scenario.loading import scenario_from_dict
from synform.scenario.overrides import apply_overrides
from synform.scenario.schema import Scenario
from synform.sim.events import DELIVER, TICK, EventQueue
from synform.sim_world.metrics import SUSTAIN_S, longest_run_s, sustained_start

MODES = ("syn_point", "envelope", "buffer")
PHASE_FROM_S = 10.0  # "phase error after 10 s": ticks at true time >= this
DRIFT_PPM = 100.0
STEP_S = 5.0
JUMP_AT_S = 12.0
VIOLATION_FRACTION = 0.01
TOL = 1e-8  # steps: float rounding of a claim and of the truth


def base_scenario(overrides: Sequence[str] = ()) -> dict:
    """The study's two-robot scenario as a raw dict, with ``--set`` overrides applied."""
    raw = {
        "name": "sync_study",
        "duration_s": 30.0,
        "period_s": 0.1,
        "seed": 0,
        "controller": {"horizon": 10},
        "network": {"dmin_s": 0.0, "dmax_s": 1.0},
        "robots": {
            "leader": {"reference": {"v_mps": 1.0, "w_radps": 0.0}},
            "follower": {"leader": "leader", "rho_m": 1.0, "phi_deg": 0.0, "pose": {"x_m": -1.0}},
        },
    }
    raw = apply_overrides(raw, list(overrides))
    scenario_from_dict(raw)  # fail early, naming the field
    return raw


@dataclass(frozen=True)
class Variant:
    name: str
    description: str
    whole_periods: bool = False
    drift: bool = False
    clock_steps: bool = False
    offset_jump: bool = False
    violation_fraction: float = 0.0


VARIANTS = {
    v.name: v
    for v in (
        Variant("steps", "whole-period delays (the paper's setting)", whole_periods=True),
        Variant("continuous", "continuous delays"),
        Variant("drift", "continuous delays, clocks at ±100 ppm", drift=True),
        Variant(
            "clock_step",
            "drift; wall clocks step ±5 s (follower at 10 s, drift flips; leader at 15 s)",
            drift=True,
            clock_steps=True,
        ),
        Variant(
            "offset_jump",
            "drift; the leader's seq timeline jumps ±5 s at 12 s (seq skip / stall)",
            drift=True,
            offset_jump=True,
        ),
        Variant(
            "violations",
            "continuous delays, 1 % of messages beyond dmax",
            violation_fraction=VIOLATION_FRACTION,
        ),
    )
}


@dataclass(frozen=True)
class Trial:
    """One trial's random draws, shared by every mode."""

    index: int
    link_seed: int
    leader_offset_s: float
    follower_offset_s: float
    leader_drift_sign: float
    follower_drift_sign: float
    follower_step_sign: float
    leader_step_sign: float
    jump_sign: float


def draw_trial(seed: int, index: int) -> Trial:
    rng = np.random.default_rng([seed, index])
    off = rng.uniform(-10.0, 10.0, size=2)
    signs = rng.choice([-1.0, 1.0], size=5)
    return Trial(index, seed + index, float(off[0]), float(off[1]), *map(float, signs))


def trial_scenario(raw: dict, variant: Variant, trial: Trial, mode: str) -> Scenario:
    """The validated two-robot scenario of one (variant, trial, mode)."""
    net = raw["network"]
    period = raw["period_s"]
    if variant.whole_periods:
        delay = {
            "dist": "uniform_steps",
            "min_steps": math.ceil(net["dmin_s"] / period - 1e-9),
            "max_steps": math.floor(net["dmax_s"] / period + 1e-9),
        }
    else:
        delay = {"dist": "uniform", "min_s": net["dmin_s"], "max_s": net["dmax_s"]}
    drift_l = variant.drift * DRIFT_PPM * trial.leader_drift_sign
    drift_f = variant.drift * DRIFT_PPM * trial.follower_drift_sign
    clock_l = {"offset_s": trial.leader_offset_s, "drift_ppm": drift_l, "events": []}
    clock_f = {"offset_s": trial.follower_offset_s, "drift_ppm": drift_f, "events": []}
    if variant.clock_steps:
        step_f = STEP_S * trial.follower_step_sign
        clock_f["events"] = [{"at_s": 10.0, "step_s": step_f, "drift_ppm": -drift_f}]
        clock_l["events"] = [{"at_s": 15.0, "step_s": STEP_S * trial.leader_step_sign}]
    leader, follower = (dict(r) for r in raw["robots"].values())
    leader["clock"], follower["clock"] = clock_l, clock_f
    follower["delay_mode"] = mode
    names = list(raw["robots"])
    network = {**net, "delay": delay}
    if variant.violation_fraction:
        # That fraction arrives up to (dmax - dmin) beyond dmax (the link models' violation).
        extra = {"dist": "uniform", "min_s": 1e-6, "max_s": net["dmax_s"] - net["dmin_s"]}
        network["violation"] = {"p": variant.violation_fraction, "extra": extra}
    out = {
        **raw,
        "seed": trial.link_seed,
        "network": network,
        "robots": {names[0]: leader, names[1]: follower},
    }
    return scenario_from_dict(out)


@dataclass
class Trace:
    """Per follower tick: true time, phase error (nan: no estimate), claimed lock, and
    whether the truth was outside the claimed bounds (False where nothing was claimed)."""

    t_s: np.ndarray
    phase_s: np.ndarray
    locked: np.ndarray
    outside: np.ndarray
    counters: dict[str, int] = field(default_factory=dict)


def run_trial(
    scn: Scenario,
    jump_s: float = 0.0,
    jump_at_s: float = JUMP_AT_S,
) -> Trace:
    """One leader -> follower link of ``scn`` in virtual time (the sim shell's loop)."""
    (leader_id, follower_id), *_ = scn.links
    period = scn.period_s
    clock_l, clock_f = assembly.robot_clock(scn, leader_id), assembly.robot_clock(scn, follower_id)
    mono0_l, mono0_f = first_tick_mono(clock_l, period, 0.0), first_tick_mono(clock_f, period, 0.0)
    link = assembly.build_links(scn, scn.seed)[(leader_id, follower_id)]
    source = make_leader_source(scn.robots[follower_id].delay_mode, assembly.delay_params(scn))
    traj = np.zeros((scn.controller.horizon + 1, 5))
    traj[:, 3] = 1.0
    skip = round(jump_s / period) if jump_s > 0 else 0  # seq skip: the timeline jumps later
    stall_s = -jump_s if jump_s < 0 else 0.0  # stall: the timeline jumps earlier
    seq_shift = 0
    mono_of_seq: dict[int, float] = {}

    queue = EventQueue(scn.duration_s)
    push = queue.push

    def tick_true(mono0: float, clock: SkewedClock, step: int) -> float:
        return clock.true_at_mono(mono0 + step * period)

    push(tick_true(mono0_l, clock_l, 0), TICK, (leader_id, 0))
    push(tick_true(mono0_f, clock_f, 0), TICK, (follower_id, 0))
    inbox: list[Received] = []
    ts: list[float] = []
    phases: list[float] = []
    locks: list[bool] = []
    outside: list[bool] = []
    for t, kind, item in queue:
        if kind == DELIVER:
            inbox.append(Received(item, clock_f.mono(t) - mono0_f))  # type: ignore[arg-type]
            continue
        rid, step = item  # type: ignore[misc]
        if rid == leader_id:
            mono = mono0_l + step * period
            stalled = stall_s > 0.0 and jump_at_s <= t < jump_at_s + stall_s
            if stalled:
                seq_shift -= 1
            else:
                if skip and t >= jump_at_s:
                    seq_shift, skip = seq_shift + skip, 0
                seq = step + seq_shift
                mono_of_seq[seq] = mono
                msg = StateMsg(leader_id, 0, seq, clock_l.local(t), period, traj)
                for t_deliver, _ in link.transmit(t, b""):
                    push(t_deliver, DELIVER, msg)
            push(tick_true(mono0_l, clock_l, step + 1), TICK, (rid, step + 1))
            continue
        est = source.tick(step, clock_f.local(t), inbox)
        inbox = []
        phase = math.nan
        if est.seq is not None:
            phase = t - clock_l.true_at_mono(mono_of_seq[est.seq] + est.ahead_steps * period)
        ts.append(t)
        phases.append(phase)
        locks.append(bool(est.sync is not None and est.sync.locked))
        # The leader's true seq now: its oscillator's step plus the seq timeline's jumps.
        u = (clock_l.mono(t) - mono0_l) / period + seq_shift
        claim = est.sync
        outside.append(claim is not None and not claim.step_lo - TOL <= u <= claim.step_hi + TOL)
        push(tick_true(mono0_f, clock_f, step + 1), TICK, (rid, step + 1))
    return Trace(
        np.array(ts), np.array(phases), np.array(locks), np.array(outside), dict(source.counters)
    )


# -- metrics ------------------------------------------------------------------------------


def _first(t_s: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t_s[idx[0]]) if idx.size else None


def trace_metrics(tr: Trace, period_s: float) -> dict:
    """Ground truth for one trial: aligned ⇔ |phase error| < δ, synced at the start of a
    sustained alignment, as ``sim_world.metrics`` defines them."""
    aligned = np.abs(np.nan_to_num(tr.phase_s, nan=np.inf)) < period_s
    start = sustained_start(tr.t_s, aligned, SUSTAIN_S)
    sync_s = None if start is None else float(tr.t_s[start])
    out: dict = {
        "sync_s": sync_s,
        "lock_s": _first(tr.t_s, tr.locked),
        "phase_ms": 1e3 * np.abs(tr.phase_s[(tr.t_s >= PHASE_FROM_S) & ~np.isnan(tr.phase_s)]),
        "max_outage_s": None,
        "unrecovered": False,
        # Wrong: locked while misaligned, or while the truth is outside the claimed bounds.
        "wrong_lock_s": longest_run_s(tr.t_s, tr.locked & (~aligned | tr.outside), period_s)[0],
        "bound_violations": int(np.count_nonzero(tr.outside)),
    }
    if sync_s is not None:
        after = tr.t_s >= sync_s
        out["max_outage_s"], _, out["unrecovered"] = longest_run_s(
            tr.t_s[after], ~aligned[after], period_s
        )
    return out


def _rank(values: Sequence[float | None], q: float) -> float | None:
    """Nearest-rank percentile with None as +inf (a trial that never got there)."""
    if not values:
        return None
    xs = sorted(math.inf if v is None else v for v in values)
    x = xs[max(0, math.ceil(q / 100.0 * len(xs)) - 1)]
    return None if math.isinf(x) else x


def _pct(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if values.size else None


def summarize(per_trial: Sequence[dict], locks_reported: bool) -> dict:
    sync = [m["sync_s"] for m in per_trial]
    phase = np.concatenate([m["phase_ms"] for m in per_trial]) if per_trial else np.array([])
    aligned = [m for m in per_trial if m["sync_s"] is not None]
    outages = [m["max_outage_s"] for m in aligned]
    n = len(per_trial)
    out = {
        "trials": n,
        "median_sync_s": _rank(sync, 50),
        "p90_sync_s": _rank(sync, 90),
        "mean_sync_s": float(np.mean([s for s in sync if s is not None])) if aligned else None,
        "never_fraction": (n - len(aligned)) / n if n else None,
        "phase_error_ms_p50": _pct(phase, 50),
        "phase_error_ms_p90": _pct(phase, 90),
        "phase_error_ms_p99": _pct(phase, 99),
        "max_outage_s_p50": _rank(outages, 50),
        "max_outage_s_p90": _rank(outages, 90),
        "max_outage_s_max": max(outages) if outages else None,
        "unrecovered_fraction": (
            sum(m["unrecovered"] for m in aligned) / len(aligned) if aligned else None
        ),
        "sync_times_s": sync,
    }
    if locks_reported:
        locks = [m["lock_s"] for m in per_trial]
        out["median_lock_s"] = _rank(locks, 50)
        out["p90_lock_s"] = _rank(locks, 90)
        out["never_locked_fraction"] = sum(v is None for v in locks) / n if n else None
        out["wrong_lock_s_max"] = max(m["wrong_lock_s"] for m in per_trial) if n else None
        out["envelope_bound_violations"] = sum(m["bound_violations"] for m in per_trial)
        out["bound_violation_trials"] = sum(m["bound_violations"] > 0 for m in per_trial)
    return out


def theory(scn: Scenario) -> dict:
    """Syn-point timing for uniform delays (docs/sync.md: the paper's 1/(D̄−D)² is off by one).

    Whole periods: an instant is a syn point with probability 1/K², K = D̄ − D + 1; the
    first can come D̄ periods in, then the wait is geometric. Continuous delays: the pair
    (s, s + D̄ − D) must span the whole range and share an instant, 1/(6·(K−1)²) (derived
    for uniform delays and a uniformly random tick phase).
    """
    d, dmax, k = scn.period_s, scn.dmax_steps, scn.dmax_steps - scn.dmin_steps + 1
    ticks = max(0.0, scn.duration_s / d - dmax)
    out: dict = {"K": k}
    p_steps = 1.0 / k**2
    if k > 1:
        rate = -math.log1p(-p_steps)
        out.update(
            theory_syn_point_mean_s=d * k**2,
            theory_syn_point_median_s=d * (dmax + math.log(2.0) / rate),
            theory_syn_point_p90_s=d * (dmax + math.log(10.0) / rate),
            theory_syn_point_never_fraction=(1.0 - p_steps) ** ticks,
            theory_syn_point_continuous_mean_s=d * 6 * (k - 1) ** 2,
            theory_syn_point_continuous_never_fraction=(1.0 - 1.0 / (6 * (k - 1) ** 2)) ** ticks,
        )
    return out


def run_study(
    raw: dict,
    trials: int,
    seed: int,
    variants: Sequence[str] = tuple(VARIANTS),
    modes: Sequence[str] = MODES,
    progress: Callable[[], None] | None = None,
) -> dict:
    """The study's JSON (docs/sync.md): per variant, per mode, over ``trials`` seeds."""
    draws = [draw_trial(seed, i) for i in range(trials)]
    out_variants: dict = {}
    scn0 = scenario_from_dict(raw)
    for vname in variants:
        v = VARIANTS[vname]
        modes_out = {}
        for mode in modes:
            per_trial = []
            for tr in draws:
                scn = trial_scenario(raw, v, tr, mode)
                jump_s = STEP_S * tr.jump_sign if v.offset_jump else 0.0
                trace = run_trial(scn, jump_s)
                per_trial.append(trace_metrics(trace, scn.period_s))
                if progress is not None:
                    progress()
            modes_out[mode] = summarize(per_trial, locks_reported=mode == "envelope")
        out_variants[vname] = {"description": v.description, "modes": modes_out}
    headline = "steps" if "steps" in out_variants else next(iter(out_variants), None)
    return {
        "study": "sync",
        "seed": seed,
        "trials": trials,
        "duration_s": scn0.duration_s,
        "period_s": scn0.period_s,
        "dmin_steps": scn0.dmin_steps,
        "dmax_steps": scn0.dmax_steps,
        "phase_from_s": PHASE_FROM_S,
        **theory(scn0),
        "headline_variant": headline,
        "modes": out_variants[headline]["modes"] if headline else {},
        "variants": out_variants,
    }
