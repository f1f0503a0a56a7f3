"""Alg. 2 (ordered buffer) on hand-built sequences: one shared clock, or two (timed_link)."""

from __future__ import annotations

import numpy as np
from delay_fixtures import (
    PERIOD,
    TimedTick,
    arrivals,
    leader_msg,
    params,
    target_step,
    timed_link,
)

from synform.agents.clock import SkewedClock
from synform.agents.delay import Status
from synform.agents.delay.alg2_ordered_buffer import OrderedBuffer
from synform.messages import Received


def run(buf: OrderedBuffer, inboxes: dict, steps: range) -> list:
    return [buf.tick(r, r * PERIOD, inboxes.get(r, [])) for r in steps]


def test_out_of_order_messages_give_the_state_for_now() -> None:
    rng = np.random.default_rng(3)
    delays = {s: int(rng.integers(0, 6)) for s in range(200)}
    buf = OrderedBuffer(params(0, 5))
    ests = run(buf, arrivals(delays), range(200))
    started = [e for e in ests if e.status is not Status.WAITING]
    assert len(started) > 180
    for r, e in enumerate(ests):
        if e.status is Status.FRESH:
            assert target_step(e.state) == r
    assert all(e.status is Status.FRESH for e in ests[10:])
    assert buf.counters["late"] == 0 and buf.counters["miss"] == 0


def test_missing_message_is_a_counted_miss_bridged_by_an_older_prediction() -> None:
    delays = {s: 2 for s in range(50)}
    del delays[20]
    buf = OrderedBuffer(params(0, 5))
    ests = run(buf, arrivals(delays), range(50))
    hole = [(r, e) for r, e in enumerate(ests) if e.status is Status.PREDICTED]
    assert [r for r, _ in hole] == [25]  # message 20 was meant for step 20 + Dmax
    r, e = hole[0]
    assert e.seq == 19 and target_step(e.state) == r  # message 19, one step further ahead
    assert buf.counters["miss"] == 1


def test_duplicates_are_counted_and_harmless() -> None:
    inboxes = arrivals({s: 1 for s in range(30)})
    for r in list(inboxes):
        inboxes[r] = inboxes[r] * 2
    buf = OrderedBuffer(params(0, 5))
    ests = run(buf, inboxes, range(30))
    assert buf.counters["duplicate"] == 29
    assert all(target_step(e.state) == r for r, e in enumerate(ests) if e.state is not None)


def test_a_message_later_than_the_bound_is_dropped_not_misplaced() -> None:
    delays = {s: 1 for s in range(40)}
    delays[20] = 7  # Dmax = 5: its slot (step 25) has passed when it arrives at 27
    buf = OrderedBuffer(params(0, 5))
    ests = run(buf, arrivals(delays), range(40))
    assert buf.counters["late"] == 1
    assert ests[25].status is Status.PREDICTED
    assert all(target_step(e.state) == r for r, e in enumerate(ests) if e.state is not None)


def test_waits_until_the_first_message() -> None:
    buf = OrderedBuffer(params(0, 5))
    assert buf.ring.size == 5 + 1  # MsgBuf[D̄ + 1]
    assert buf.tick(0, 0.0, []).status is Status.WAITING


def test_a_clock_offset_misplaces_every_message() -> None:
    """Alg. 2 trusts stime: a sender clock 1.37 s ahead shifts what it takes for now."""
    delays = {s: 2 for s in range(60)}
    buf = OrderedBuffer(params(0, 5))
    ests = run(buf, arrivals(delays, stime_offset_s=-1.37), range(60))
    used = [(r, e) for r, e in enumerate(ests) if e.state is not None]
    assert used and all(target_step(e.state) != r for r, e in used)


def run_timed(buf: OrderedBuffer, ticks: list[TimedTick]) -> list:
    return [buf.tick(tk.step, tk.local_s, tk.inbox) for tk in ticks]


def test_a_receiver_lagging_60_ms_with_every_delay_at_the_bound_does_not_lag_a_ring() -> None:
    """Eq. 21 reads 6 periods for a D̄ = 5 message seen 60 ms after it arrived; eq. 22's
    modulo would file it as a zero delay (a whole ring behind, every estimate fresh).
    Clamped to D̄, the follower lags only the 60 ms of phase."""
    receiver = SkewedClock(offset_s=0.04)  # samples at true 0.06, 0.16, ...: 60 ms behind
    ticks = timed_link(80, lambda seq: 5 * PERIOD, receiver=receiver)
    buf = OrderedBuffer(params(0, 5))
    ests = run_timed(buf, ticks)
    used = [(tk, e) for tk, e in zip(ticks, ests, strict=True) if e.state is not None]
    assert len(used) > 70 and all(e.status is Status.FRESH for _, e in used)
    for tk, e in used:
        assert -1.0 < target_step(e.state) - tk.sender_step <= 0.0, (tk.step, e)
    assert buf.counters["delay_above_bound"] == 1 and buf.counters["delay_below_bound"] == 0


def test_a_reading_below_the_minimum_is_clamped_to_it_and_then_right() -> None:
    """A receiver clock 0.3 s behind reads a 2-period message as −1 periods old; with
    D = 2 the clamp files it exactly."""
    ticks = timed_link(60, lambda seq: 2 * PERIOD, receiver=SkewedClock(offset_s=-0.3))
    buf = OrderedBuffer(params(2, 5))
    ests = run_timed(buf, ticks)
    used = [(tk, e) for tk, e in zip(ticks, ests, strict=True) if e.state is not None]
    assert len(used) > 50
    assert all(abs(target_step(e.state) - tk.sender_step) < 1e-6 for tk, e in used)
    assert buf.counters["delay_below_bound"] == 1 and buf.counters["delay_above_bound"] == 0


def test_every_epochs_first_reading_is_checked_and_the_bounds_themselves_pass() -> None:
    buf = OrderedBuffer(params(1, 5))

    def first_message(epoch: int, age_s: float) -> None:
        m = leader_msg(0, epoch=epoch)  # stime 0: eq. 21 reads age_s
        buf.tick(100 * epoch, age_s, [Received(m, age_s)])

    first_message(0, 0.5)  # exactly D̄
    first_message(1, 0.1)  # exactly D
    assert buf.counters["delay_above_bound"] == buf.counters["delay_below_bound"] == 0
    for epoch, age_s in enumerate((0.7, 0.8, 0.0, -3.0), start=2):
        first_message(epoch, age_s)
    assert buf.counters["delay_above_bound"] == 2 and buf.counters["delay_below_bound"] == 2
    assert buf.counters["epoch_change"] == 5
