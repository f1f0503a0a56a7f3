"""A put from a callback racing the session's close sends nothing and says so; it never
raises into the callback (a world's command callback once logged a traceback there)."""

from __future__ import annotations

import pytest
import zenoh

from synform.runtime.transport import Publisher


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
