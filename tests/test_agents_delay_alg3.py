"""Alg. 3 (syn points) on hand-built sequences: no clock is trusted."""

from __future__ import annotations

import numpy as np
import pytest
from delay_fixtures import PERIOD, TimedTick, arrivals, jittered, params, target_step, timed_link

from synform.agents.clock import SkewedClock
from synform.agents.delay import Status
from synform.agents.delay.alg3_syn_point import SynPointBuffer


def run(buf, inboxes, steps, clock_offset_s=0.0):
    return [buf.tick(r, r * PERIOD + clock_offset_s, inboxes.get(r, [])) for r in steps]


def test_buffer_size_and_first_message_placement() -> None:
    buf = SynPointBuffer(params(1, 5))
    assert buf.ring.size == 3 * 5 + 1
    inbox = arrivals({10: 3})[13]
    est = buf.tick(13, 1.3, inbox)
    assert buf.pos == (2 * 5 + 0) % 16  # 2·Dmax + idx, idx was 0
    assert est.status is Status.WAITING  # it is used 2·Dmax instants later, not now


def test_syn_point_at_an_exact_instant_aligns_idx() -> None:
    dmin, dmax = 1, 5
    buf = SynPointBuffer(params(dmin, dmax))
    delays = {s: 3 for s in range(0, 40)}
    delays[40], delays[44] = dmax, dmin  # both arrive at step 45: spread Dmax - Dmin
    for s in range(41, 60):
        delays.setdefault(s, 3)
    ests = run(buf, arrivals(delays), range(60))
    syn = [r for r, e in enumerate(ests) if e.syn_point]
    assert syn == [45]
    assert target_step(ests[45].state) == 45
    assert all(
        target_step(e.state) == r for r, e in enumerate(ests[45:], 45) if e.state is not None
    )
    assert buf.counters["syn_points"] == 1


def test_near_miss_is_not_a_syn_point_and_stays_conservative() -> None:
    dmin, dmax = 1, 5
    buf = SynPointBuffer(params(dmin, dmax))
    delays = {s: 3 for s in range(60)}
    delays[41], delays[44] = dmax - 1, dmin  # spread Dmax - Dmin - 1 at step 45
    ests = run(buf, arrivals(delays), range(60))
    assert not any(e.syn_point for e in ests)
    # The first message (delay d0 = 3) was assumed to have none and stored 2·Dmax ahead,
    # so every state used lags now by Dmax + d0 periods: late, never from the future.
    lags = {r - target_step(e.state) for r, e in enumerate(ests) if e.state is not None}
    assert lags == {dmax + 3}


def test_aligns_under_random_delays_whatever_the_clocks_say() -> None:
    rng = np.random.default_rng(11)
    dmin, dmax = 0, 4
    delays = {s: int(rng.integers(dmin, dmax + 1)) for s in range(400)}
    buf = SynPointBuffer(params(dmin, dmax))
    ests = run(buf, arrivals(delays, stime_offset_s=1234.5), range(400), clock_offset_s=-77.0)
    first_syn = next(r for r, e in enumerate(ests) if e.syn_point)
    after = [(r, e) for r, e in enumerate(ests) if r >= first_syn and e.state is not None]
    assert after and all(target_step(e.state) == r for r, e in after)
    before = [(r, e) for r, e in enumerate(ests) if r < first_syn and e.state is not None]
    assert all(target_step(e.state) <= r for r, e in before)  # never from the future


def test_new_sender_epoch_restarts_alignment() -> None:
    buf = SynPointBuffer(params(0, 2))
    run(buf, arrivals({s: 1 for s in range(30)}), range(30))
    inbox = arrivals({0: 1}, epoch=7)[1]
    est = buf.tick(31, 3.1, inbox)
    assert buf.counters["epoch_change"] == 1
    assert est.status is Status.WAITING and buf.seq == 0
    stale = arrivals({29: 1}, epoch=0)[30]
    buf.tick(32, 3.2, stale)
    assert buf.counters["old_epoch"] == 1


def whole_periods(seed: int, dmin: int, dmax: int):
    rng = np.random.default_rng(seed)
    table = rng.integers(dmin, dmax + 1, size=100_000)
    return lambda seq: float(table[seq]) * PERIOD


def lag_steps(tk: TimedTick, est) -> float:
    """How far the estimate's instant trails the sender's true step (periods)."""
    return tk.sender_step - target_step(est.state)


@pytest.mark.parametrize("seed", range(4))
def test_a_syn_point_under_any_phase_lags_by_less_than_one_period_never_ahead(seed) -> None:
    """Phases offset by a random fraction of δ, jittered delays within [D, D̄]: at every
    syn point the estimate trails the sender by the phase difference, in [0, δ)."""
    rng = np.random.default_rng(seed)
    receiver = SkewedClock(offset_s=float(rng.uniform(-5.0, 5.0)))
    sender = SkewedClock(offset_s=float(rng.uniform(-5.0, 5.0)))
    delay = whole_periods(seed, 1, 5) if seed % 2 else jittered(seed, 0.1, 0.5)
    ticks = timed_link(3000, delay, sender=sender, receiver=receiver)
    buf = SynPointBuffer(params(1, 5))
    syn = []
    for tk in ticks:
        est = buf.tick(tk.step, tk.local_s, tk.inbox)
        if est.syn_point:
            syn.append(lag_steps(tk, est))
    phase = (receiver.offset_s - sender.offset_s) / PERIOD
    expected = (-phase) % 1.0  # the receiver samples this fraction of δ after the sender
    assert syn, "no syn point in 300 s"
    assert all(-1e-6 <= lag < 1.0 for lag in syn), syn
    assert np.allclose(syn, expected, atol=1e-6) or np.allclose(syn, expected - 1.0, atol=1e-6)
    assert buf.counters["syn_realign"] == 0 and buf.counters["syn_shift"] == 0


def test_drift_across_a_period_moves_the_alignment_by_one_counted() -> None:
    """A receiver 2000 ppm fast gains a period every 50 s: each crossing shows as one
    syn point moving idx by one (``syn_shift``), and each syn point still lags in [0, δ)."""
    ticks = timed_link(2000, whole_periods(7, 1, 5), receiver=SkewedClock(drift_ppm=2000.0))
    buf = SynPointBuffer(params(1, 5))
    lags = [
        lag_steps(tk, est)
        for tk in ticks
        if (est := buf.tick(tk.step, tk.local_s, tk.inbox)).syn_point
    ]
    assert len(lags) > 20
    assert all(-1e-6 <= lag < 1.0 for lag in lags), lags
    assert 3 <= buf.counters["syn_shift"] <= 4  # 200 s · 2000 ppm = 0.4 s: four crossings
    assert buf.counters["syn_realign"] == 0


def test_a_syn_point_that_moves_idx_by_more_than_one_is_a_counted_realign() -> None:
    """A message 3 periods beyond D̄ arriving with one at D fakes a syn point 3 periods off:
    taken (the newest evidence), and counted; a new epoch forgets the alignment, so its
    first syn point is neither a shift nor a realign."""
    dmin, dmax = 1, 5
    delays = {s: 3 for s in range(80)}
    delays[40], delays[44] = dmax, dmin  # a true syn point at 45
    delays[60], delays[64] = dmax + 3, dmin + 3  # both at 68: span D̄ − D, oldest at D̄ + 3
    delays[65] = 2  # (not at 68 too)
    buf = SynPointBuffer(params(dmin, dmax))
    ests = run(buf, arrivals(delays), range(80))
    assert [r for r, e in enumerate(ests) if e.syn_point] == [45, 68]
    assert buf.counters["syn_realign"] == 1 and buf.counters["syn_shift"] == 0
    assert target_step(ests[68].state) == 65  # 3 periods behind, as the fake says
    later = {s: 3 for s in range(100)}
    later[40], later[44] = dmax, dmin
    inboxes = arrivals(later, epoch=1)
    for r in range(100):
        buf.tick(80 + r, (80 + r) * PERIOD, inboxes.get(r, []))
    assert buf.counters["epoch_change"] == 1 and buf.counters["syn_realign"] == 1
    assert buf.counters["syn_points"] == 3
