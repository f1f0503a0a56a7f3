"""Races with a Zenoh object's own lock: a put from a callback racing the session's close
sends nothing and says so, never raising into the callback (a world's command callback
once logged a traceback there); undeclaring a subscription whose callback is running waits
for it instead of raising."""

from __future__ import annotations

import pytest
import zenoh

from synform.runtime.transport import Publisher, Subscription


class _Closing:
    """A Zenoh publisher as a put finds it while another thread closes the session."""

    def __init__(self, error: Exception) -> None:
        self.error = error

    def put(self, payload: bytes) -> None:
        raise self.error


@pytest.mark.parametrize(
    "error",
    [zenoh.ZError("undeclared"), RuntimeError("Already mutably borrowed")],
    ids=["undeclared", "being_undeclared"],
)
def test_a_put_while_the_publisher_closes_is_refused_not_raised(error: Exception) -> None:
    assert Publisher(_Closing(error)).put_unless_closed(b"pose") is False


def test_any_other_error_is_not_taken_for_a_close() -> None:
    with pytest.raises(ValueError):
        Publisher(_Closing(ValueError("bad payload"))).put_unless_closed(b"pose")


class _Busy:
    """A Zenoh subscriber whose callback runs during the first ``busy`` undeclares."""

    def __init__(self, busy: int) -> None:
        self.busy, self.undeclared = busy, False

    def undeclare(self) -> None:
        if self.busy:
            self.busy -= 1
            raise RuntimeError("Already borrowed")
        self.undeclared = True


class _Bus:
    def __init__(self, *declared: object) -> None:
        self._declared = list(declared)


def test_undeclaring_while_the_callback_runs_waits_for_it() -> None:
    sub = _Busy(busy=3)
    bus = _Bus(sub)
    Subscription(bus, sub).undeclare()  # type: ignore[arg-type]
    assert sub.undeclared and sub.busy == 0
    assert bus._declared == []
    Subscription(bus, sub).undeclare()  # type: ignore[arg-type]  # once only: a no-op now
