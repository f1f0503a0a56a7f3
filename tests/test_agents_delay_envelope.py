"""The offset envelope on hand-built message sequences (pure, no sim).

A sender samples at receiver-clock times ``T(s) = c0 + s·δ·(1 + β)``; each message arrives
``delay`` later and lands in the first receiver tick at or after its arrival. Ground
truth is the sender's step at the tick, ``u = (t − c0) / (δ·(1 + β))``; the estimate's
instant is ``seq + ahead_steps``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import astuple, dataclass

import numpy as np
import pytest
from delay_fixtures import TimedTick, jittered, timed_link
from hypothesis import example, given, settings
from hypothesis import strategies as st

from synform.agents.clock import ClockEvent, SkewedClock
from synform.agents.delay import DelayParams, LeaderEstimate, Status, make_leader_source
from synform.agents.delay.envelope import EnvelopeSync
from synform.messages import Received, StateMsg
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario

D = 0.1  # δ
PARAMS = DelayParams(dmin_steps=0, dmax_steps=10, period_s=D, max_ahead_steps=10)
TRAJ = np.array([[k * D, 0.0, 0.0, 1.0, 0.0] for k in range(11)])


@dataclass
class Tick:
    step: int
    t_s: float  # receiver clock (true time here)
    est: LeaderEstimate
    true_u: float

    @property
    def err_steps(self) -> float:
        """Estimated minus true sender step (negative: lagging, the safe side)."""
        assert self.est.seq is not None
        return self.est.seq + self.est.ahead_steps - self.true_u


def drive(
    src: EnvelopeSync,
    delays: Callable[[int], float | None] | list[float],
    n_ticks: int,
    c0_s: float = 0.037,
    beta: float = 0.0,
    seq_of: Callable[[int], int] = lambda k: k,
    send_time: Callable[[int], float | None] | None = None,
    period_s: float = D,
) -> Iterator[Tick]:
    """Run the receiver for ``n_ticks``; ``delays(k)`` for sender tick k (None: lost)."""
    get = delays if callable(delays) else (lambda k: delays[k] if k < len(delays) else 0.5)
    sender_period = D * (1.0 + beta)
    arrivals = []
    truth: dict[int, float] = {}  # seq -> receiver time it was sampled at
    k = 0
    while True:
        t_send = c0_s + k * sender_period if send_time is None else send_time(k)
        if t_send is not None and t_send > n_ticks * D + 3.0:
            break
        dk = get(k)
        if t_send is not None and dk is not None:
            seq = seq_of(k)
            truth[seq] = t_send
            msg = StateMsg("L", 0, seq, 1000.0 + t_send, period_s, TRAJ)
            arrivals.append((t_send + dk, msg))
        k += 1
    arrivals.sort(key=lambda a: a[0])
    i = 0
    for r in range(n_ticks):
        t = r * D
        inbox = []
        while i < len(arrivals) and arrivals[i][0] <= t:
            ta, m = arrivals[i]
            inbox.append(Received(m, ta))  # on the receiver's oscillator, from instant 0
            i += 1
        est = src.tick(r, t, inbox)
        # True sender step: the seq timeline that is current at t (piecewise for jumps).
        newest = max((s for s, ts in truth.items() if ts <= t), default=None)
        true_u = math.nan
        if newest is not None:
            true_u = newest + (t - truth[newest]) / sender_period
        yield Tick(r, t, est, true_u)


def test_envelope_is_registered_and_configurable(configs) -> None:
    assert isinstance(make_leader_source("envelope", PARAMS), EnvelopeSync)
    scn = load_scenario(configs / "paper_4_3_envelope.toml")
    assert {r.delay_mode for r in scn.robots.values() if r.leader} == {"envelope"}
    assert scn.sync.max_drift_ppm == 200.0
    with pytest.raises(ScenarioError, match=r"^sync\.max_drift_ppm"):
        load_scenario(configs / "paper_4_3_envelope.toml", ["sync.max_drift_ppm=-1"])


def test_exact_at_the_instant_both_extreme_delays_have_been_seen() -> None:
    """Whole-period delays: locked exactly when the spread of t − s·δ reaches (D̄ − D)·δ."""
    delays = [0.5] * 40
    delays[12] = 1.0  # D̄: arrives at T(22)
    delays[25] = 0.0  # D: arrives at T(25), completing the spread
    ticks = list(drive(EnvelopeSync(PARAMS), delays, 40))
    second_extreme = 0.037 + 25 * D
    for tk in ticks:
        if tk.est.sync is None:
            continue
        before = tk.t_s < second_extreme
        assert tk.est.sync.locked is (not before), tk
        if not before:
            assert abs(tk.err_steps) * D < 1e-3  # sub-millisecond phase
    # Alg. 3 never gets a syn point here: no instant receives seqs 10 apart.
    syn = make_leader_source("syn_point", PARAMS)
    assert not any(t.est.syn_point for t in drive(syn, delays, 40))  # type: ignore[arg-type]


@settings(max_examples=40, deadline=None)
@given(
    delays=st.lists(st.floats(0.0, 1.0), min_size=60, max_size=60),
    c0=st.floats(0.0, 0.099),
    whole=st.booleans(),
)
@example(delays=[0.0] * 48 + [1.0] * 11 + [0.0], c0=0.03125, whole=False)  # a horizon clamp
def test_safe_end_before_lock_and_within_the_claim_after(delays, c0, whole) -> None:
    """The truth lies in the claimed bounds at every instant. Before lock the instant used
    has surely passed and its message has surely arrived; after it, the instant is within
    half the claimed width of the truth, or of where the newest message's prediction ends
    when that is short of the truth (sent D̄ + a fraction of a period ago: the horizon
    clamp, a lag under one period)."""
    if whole:
        delays = [round(d * 10) / 10 for d in delays]
    for tk in drive(EnvelopeSync(PARAMS), delays, 60, c0_s=c0):
        if tk.est.seq is None:
            assert tk.est.status is Status.WAITING
            continue
        sync = tk.est.sync
        assert sync.step_lo - 1e-9 <= tk.true_u <= sync.step_hi + 1e-9, tk
        assert sync.width_s == pytest.approx((sync.step_hi - sync.step_lo) * D)
        if not sync.locked:
            assert tk.err_steps <= 1e-3  # never ahead of the truth
            assert tk.est.status is Status.FRESH  # the message meant for now had arrived
        else:
            reach = min(tk.true_u, tk.est.seq + PARAMS.max_ahead_steps)
            half = 0.5 * (sync.step_hi - sync.step_lo)
            assert abs(tk.est.seq + tk.est.ahead_steps - reach) <= half + 1e-9, tk


def test_continuous_delays_reach_millisecond_phase() -> None:
    rng = np.random.default_rng(4)
    delays = list(rng.uniform(0.0, 1.0, 400))
    ticks = list(drive(EnvelopeSync(PARAMS), delays, 300))
    late = [abs(t.err_steps) * D for t in ticks if t.t_s >= 10.0]
    assert all(t.est.sync.locked for t in ticks if t.t_s >= 10.0)
    assert np.median(late) < 5e-3
    assert max(late) < 0.02


@pytest.mark.parametrize("beta_ppm", [150.0, -150.0])
def test_drift_stays_inside_the_claim_through_window_aging(beta_ppm) -> None:
    """150 s at ±150 ppm (22 ms of slip): the bounds keep the true drift and the truth,
    the phase stays within a few ms, old messages age out, and nothing ever conflicts.
    The drift itself is not pinned: a rate that may change within ±200 ppm cannot be read
    off a line, and the slack that keeps the claim sound costs phase (median 1.3 ms at
    +150 ppm, 2.2 ms at −150 ppm; 0.44 ms without drift)."""
    rng = np.random.default_rng(5)
    delays = list(rng.uniform(0.0, 1.0, 1600))
    src = EnvelopeSync(PARAMS)
    ticks = list(drive(src, delays, 1500, beta=beta_ppm * 1e-6))
    assert src.env.poly is not None
    drifts = [p for _, p in src.env.poly.verts]
    assert min(drifts) <= beta_ppm <= max(drifts)
    late = [abs(t.err_steps) * D for t in ticks if t.t_s >= 60.0]
    assert np.median(late) < 3e-3
    assert all(t.est.sync.step_lo <= t.true_u <= t.est.sync.step_hi for t in ticks[30:])
    assert len(src.env.accepted) < 1300  # aged out: the window holds ~120 s of messages
    assert src.counters["suspect"] == src.counters["realign"] == 0


def claim_holds(tk: TimedTick, est: LeaderEstimate) -> bool:
    return est.sync is not None and est.sync.step_lo <= tk.sender_step <= est.sync.step_hi


LINK = DelayParams(dmin_steps=0, dmax_steps=5, period_s=D, max_ahead_steps=15)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 50.0])
@pytest.mark.parametrize("who", ["receiver", "sender"])
def test_a_wall_clock_step_of_any_size_changes_nothing(fraction, who) -> None:
    """Steps of 0.1δ, 0.5δ, 0.9δ and 5 s, on either robot's wall clock, at 30 s: receive
    times are on the receiver's oscillator and only the sender's seq is used, so every
    estimate is the one without the step, and the truth stays inside the claim."""
    step = ClockEvent(30.0, step_s=fraction * D)
    clocks = {"sender": SkewedClock(1.234, 40.0), "receiver": SkewedClock(-3.21, -60.0)}
    stepped = dict(clocks)
    c = clocks[who]
    stepped[who] = SkewedClock(c.offset_s, c.drift_ppm, (step,))
    runs = []
    for cl in (clocks, stepped):
        src = EnvelopeSync(LINK)
        ticks = timed_link(600, jittered(11, 0.0, 0.5), cl["sender"], cl["receiver"])
        runs.append([(tk, src.tick(tk.step, tk.local_s, tk.inbox)) for tk in ticks])
    for (_, a), (tk, b) in zip(*runs, strict=True):
        assert a.seq == b.seq and a.ahead_steps == pytest.approx(b.ahead_steps, abs=1e-9)
        if a.sync is not None:  # the same, to the rounding of the clocks' breakpoints
            assert astuple(a.sync) == pytest.approx(astuple(b.sync), abs=1e-9)
        assert b.sync is None or claim_holds(tk, b), tk
    assert any(e.sync is not None and e.sync.locked for _, e in runs[1])


def whole_periods(seed: int, dmin: int, dmax: int) -> Callable[[int], float]:
    rng = np.random.default_rng(seed)
    table = rng.integers(dmin, dmax + 1, size=100_000)
    return lambda seq: float(table[seq]) * D


@pytest.mark.parametrize("whole", [True, False])
@pytest.mark.parametrize("seed", range(2))
def test_a_drift_change_within_the_bound_keeps_the_truth_inside_the_claim(seed, whole) -> None:
    """Sender at −100 ppm, receiver at +100 ppm (−200 ppm relative, the declared bound);
    at 60 s both flip (+200 ppm relative). The line fitted to the old rate no longer
    holds, and the claim must still contain the truth at every instant."""
    sender = SkewedClock(0.5, -100.0, (ClockEvent(60.0, drift_ppm=100.0),))
    receiver = SkewedClock(-2.0, 100.0, (ClockEvent(60.0, drift_ppm=-100.0),))
    src = EnvelopeSync(LINK)
    delay = whole_periods(seed, 0, 5) if whole else jittered(seed, 0.0, 0.5)
    ticks = timed_link(1500, delay, sender, receiver)
    ests = [(tk, src.tick(tk.step, tk.local_s, tk.inbox)) for tk in ticks]
    claimed = [(tk, e) for tk, e in ests if e.sync is not None]
    assert len(claimed) > 1400
    outside = [round(tk.t_s, 1) for tk, e in claimed if not claim_holds(tk, e)]
    assert outside == []
    assert all(e.sync.locked for tk, e in claimed if tk.t_s > 10.0)
    assert src.counters["suspect"] == 0


@pytest.mark.parametrize("kind", ["stall", "skip"])
def test_sender_timeline_jump_is_detected_and_realigned_within_3_s(kind) -> None:
    """The sender's seq jumps 5 s against its sampling instants, once, at 12 s."""
    rng = np.random.default_rng(7)
    delays = list(rng.uniform(0.0, 1.0, 600))
    src = EnvelopeSync(PARAMS)
    jump_k = 120
    if kind == "stall":  # silent 5 s, then the counter continues: the timeline jumps later

        def send_time(k: int) -> float | None:
            return None if jump_k <= k < jump_k + 50 else 0.037 + k * D

        def seq_of(k: int) -> int:
            return k if k < jump_k else k - 50

        ticks = list(drive(src, delays, 300, send_time=send_time, seq_of=seq_of))
        resume_s = 0.037 + (jump_k + 50) * D
    else:  # seq skips 50: the timeline jumps earlier

        def seq_of(k: int) -> int:
            return k if k < jump_k else k + 50

        ticks = list(drive(src, delays, 300, seq_of=seq_of))
        resume_s = 0.037 + jump_k * D
    bad = [t.t_s for t in ticks if t.t_s >= resume_s and abs(t.err_steps) >= 1]
    assert bad, "the jump must be visible"
    assert max(bad) - resume_s < 3.0
    after = [t for t in ticks if t.t_s >= max(bad) + D]
    assert after and all(abs(t.err_steps) < 1 for t in after)
    if kind == "stall":
        assert src.counters["realign"] >= 1
    else:
        assert src.counters["lower_dropped"] >= 1


def test_a_late_message_in_steady_state_is_a_suspect_and_changes_nothing() -> None:
    rng = np.random.default_rng(8)
    delays = list(rng.uniform(0.0, 1.0, 300))
    delays[150] = 1.0 + 0.4  # beyond D̄
    src = EnvelopeSync(PARAMS)
    ticks = list(drive(src, delays, 250))
    assert src.counters["suspect"] == 1
    assert src.counters["realign"] == 0
    assert all(abs(t.err_steps) * D < 0.02 for t in ticks if t.t_s >= 10.0)


def test_an_early_violation_can_fake_a_lock_but_not_for_long() -> None:
    """A message beyond D̄ while the bounds are wide narrows them to a wrong place; the next
    message that arrived faster than those bounds allow refutes it (D is a floor)."""

    def delays(k: int) -> float | None:
        if k == 0:
            return 0.5
        if k == 10:
            return 1.0 + 0.45  # beyond D̄: "sent at least 0.45 s later than it was"
        return None if k < 25 else 0.3

    src = EnvelopeSync(PARAMS)
    ticks = list(drive(src, delays, 60))
    wrong = [t.t_s for t in ticks if t.est.sync and t.est.sync.locked and abs(t.err_steps) >= 1]
    assert wrong, "the violation does fake a lock"
    assert max(wrong) - min(wrong) < 2.0
    assert src.counters["lower_dropped"] == 1
    for t in ticks:
        if t.t_s > max(wrong):  # unlocked again (every later delay is 0.3 s): the safe end
            lag = 3.0 + src.bounds.slack_s / D  # the safe end: D̄ − 0.3 s, less the slack
            assert not t.est.sync.locked and -lag - 1e-3 <= t.err_steps <= 1e-3


def test_a_prediction_ending_short_of_now_is_used_at_its_end_not_dropped() -> None:
    """Horizon = D̄: if only the message sent D̄ + frac periods ago is in, the follower
    uses its last row (a lag under one period, as Alg. 3 always has) instead of braking."""
    delays = [0.0, 1.0] + [0.5] * 28 + [1.0] * 10 + [0.5] * 30  # seqs 30..39 all at D̄
    src = EnvelopeSync(PARAMS)
    ticks = list(drive(src, delays, 60))
    assert src.counters["horizon_clamp"] >= 1
    for t in ticks[5:]:
        assert t.est.status is not Status.STALE
        assert -1.0 < t.err_steps <= 1e-3


def test_new_epoch_starts_over() -> None:
    src = EnvelopeSync(PARAMS)
    ticks = list(drive(src, [0.0, 1.0] + [0.5] * 30, 30))
    assert ticks[-1].est.sync is not None and ticks[-1].est.sync.locked
    m = StateMsg("L", 1, 0, 0.0, D, TRAJ)  # restarted sender: seq 0 again
    est = src.tick(30, 3.0, [Received(m, 2.95)])
    assert src.counters["epoch_change"] == 1
    assert est.sync is not None and not est.sync.locked
    assert est.seq == 0


def test_bad_receive_times_and_duplicates_are_counted_not_used() -> None:
    src = EnvelopeSync(PARAMS)
    m0 = StateMsg("L", 0, 0, 0.0, D, TRAJ)
    assert src.tick(0, 0.0, [Received(m0, math.nan)]).status is Status.WAITING
    assert src.counters["unplaced"] == 1
    m1 = StateMsg("L", 0, 1, 0.1, D, TRAJ)
    src.tick(1, 0.1, [Received(m1, 0.05), Received(m1, 0.06)])
    assert src.counters["duplicate"] == 1
    other_period = StateMsg("L", 0, 2, 0.2, 0.05, TRAJ)
    src.tick(2, 0.2, [Received(other_period, 0.15)])
    assert src.counters["unplaced"] == 2
    assert len(src.env.accepted) == 1
