"""The naive follower of §4.2 and the delay-free framework of §3.2."""

from __future__ import annotations

from delay_fixtures import PERIOD, leader_msg, params, target_step

from synform.agents.delay import Status
from synform.agents.delay.delay_free import DelayFree
from synform.agents.delay.naive import NaiveLatest
from synform.messages import Received


def test_naive_takes_the_last_arrival_even_if_older() -> None:
    src = NaiveLatest(params())
    inbox = [Received(leader_msg(9), 1.0), Received(leader_msg(4), 1.0)]
    est = src.tick(10, 1.0, inbox)
    assert est.seq == 4 and target_step(est.state) == 4  # the sending-time state, 6 steps old


def test_naive_holds_when_nothing_arrives() -> None:
    assert NaiveLatest(params()).tick(0, 0.0, []).status is Status.HOLD


def test_delay_free_evaluates_the_newest_message_at_now() -> None:
    src = DelayFree(params())
    src.tick(5, 5 * PERIOD, [Received(leader_msg(4), 0.5), Received(leader_msg(3), 0.5)])
    est = src.tick(6, 6 * PERIOD, [])
    assert est.seq == 4 and target_step(est.state) == 6
