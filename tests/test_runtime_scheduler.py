"""The emulator's delivery scheduler: on time order, never early, bounded, robust."""

from __future__ import annotations

import threading
import time

from synform.runtime.delivery_scheduler import DeliveryScheduler, LatenessLog


def _collect(n: int):
    got: list[tuple[object, bytes, float]] = []
    done = threading.Event()

    def deliver(target: object, payload: bytes) -> None:
        got.append((target, payload, time.monotonic()))
        if len(got) == n:
            done.set()

    return got, done, deliver


def test_deliveries_come_in_time_order_fifo_on_ties_and_never_early() -> None:
    got, done, deliver = _collect(6)
    s = DeliveryScheduler(deliver)
    now = time.monotonic()
    plan = [(0.05, "c"), (0.01, "a"), (0.03, "b1"), (0.03, "b2"), (0.0, "first"), (0.06, "d")]
    for delay, name in plan:
        s.schedule(now + delay, name, name.encode())
    s.start()
    assert done.wait(5.0)
    s.stop()
    assert [t for t, _, _ in got] == ["first", "a", "b1", "b2", "c", "d"]
    assert all(p == t.encode() for t, p, _ in got)  # payloads untouched
    intended = {name: now + delay for delay, name in plan}
    assert all(at >= intended[t] for t, _, at in got)
    assert s.delivered == 6 and s.lateness.summary_ms()["n"] == 6


def test_an_earlier_item_wakes_a_waiting_scheduler() -> None:
    got, done, deliver = _collect(1)
    s = DeliveryScheduler(deliver)
    s.start()
    s.schedule(time.monotonic() + 60.0, "late", b"")
    time.sleep(0.02)  # the thread now waits for the 60 s item
    s.schedule(time.monotonic() + 0.01, "soon", b"")
    assert done.wait(5.0)
    assert got[0][0] == "soon"
    s.stop()
    assert s.discarded == 1


def test_full_scheduler_refuses_and_a_failing_sink_does_not_stop_it() -> None:
    got, done, deliver = _collect(2)

    def sink(target: object, payload: bytes) -> None:
        if target == "bad":
            raise RuntimeError("sink down")
        deliver(target, payload)

    s = DeliveryScheduler(sink, max_pending=3)
    now = time.monotonic()
    assert s.schedule(now, "bad", b"")
    assert s.schedule(now + 0.01, "ok1", b"")
    assert s.schedule(now + 0.02, "ok2", b"")
    assert not s.schedule(now, "over", b"")
    s.start()
    assert done.wait(5.0)
    s.stop()
    assert [t for t, _, _ in got] == ["ok1", "ok2"]
    assert (s.refused, s.failed, s.delivered) == (1, 1, 2)


def test_lateness_log_is_bounded_and_summarises_in_ms() -> None:
    log = LatenessLog(size=4)
    assert log.summary_ms()["p50"] is None
    for v in (1.0, 0.001, 0.002, 0.003, 0.004):  # the 1 s outlier falls out of the window
        log.add(v)
    s = log.summary_ms()
    assert s["n"] == 5 and s["max"] == 4.0


def test_lateness_log_summarises_the_errors_since_a_mark() -> None:
    log = LatenessLog(size=4)
    for v in (0.001, 0.002):
        log.add(v)
    mark = log.count
    assert log.summary_ms(since=mark) == {"n": 0, "p50": None, "p99": None, "max": None}
    for v in (0.010, 0.020, 0.030):
        log.add(v)
    s = log.summary_ms(since=mark)
    assert s["n"] == 3 and s["max"] == 30.0 and s["p50"] == 20.0
    for v in (0.005,) * 5:  # more since the mark than the log keeps: the newest ones
        log.add(v)
    s = log.summary_ms(since=mark)
    assert s["n"] == 8 and s["max"] == 5.0
