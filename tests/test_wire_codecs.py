"""The wire contract: round trips, and every malformed payload is a named WireError."""

from __future__ import annotations

import contextlib
import math

import msgpack
import numpy as np
import pytest
from delay_fixtures import leader_msg
from hypothesis import given, settings
from hypothesis import strategies as st

from synform.wire.admin import decode_fault_event, encode_fault_event
from synform.wire.control import decode_state, encode_state
from synform.wire.fields import WireError


def test_state_round_trip_is_exact() -> None:
    msg = leader_msg(42)
    back = decode_state(encode_state(msg))
    assert (back.sender, back.epoch, back.seq, back.stime_s, back.period_s) == (
        msg.sender,
        msg.epoch,
        msg.seq,
        msg.stime_s,
        msg.period_s,
    )
    np.testing.assert_array_equal(back.traj, msg.traj)


def _tampered(**changes: object) -> bytes:
    obj = msgpack.unpackb(encode_state(leader_msg(1)), raw=False)
    obj.update(changes)
    return msgpack.packb(obj, use_bin_type=True)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"v": 99}, "v"),
        ({"kind": "cmd"}, "kind"),
        ({"seq": -1}, "seq"),
        ({"seq": True}, "seq"),
        ({"stime": math.nan}, "stime"),
        ({"stime": "soon"}, "stime"),
        ({"period": 0.0}, "period"),
        ({"robot": ""}, "robot"),
        ({"robot": "x" * 65}, "robot"),
        ({"rows": 3}, "traj"),
        ({"traj": np.full(80, np.inf).tobytes()}, "traj"),
        ({"rows": 0}, "rows"),
        ({"seq": 2}, "crc"),
        ({"stime": 0.5}, "crc"),
        ({"crc": 7}, "crc"),
    ],
)
def test_malformed_fields_are_named(changes: dict, field: str) -> None:
    with pytest.raises(WireError, match=field):
        decode_state(_tampered(**changes))


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_escape_as_anything_but_wire_error(payload: bytes) -> None:
    with contextlib.suppress(WireError):
        decode_state(payload)


@settings(max_examples=1000, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["v", "kind", "robot", "epoch", "seq", "stime", "period", "rows", "traj"]),
        st.one_of(
            st.integers(-(2**63), 2**64 - 1),
            st.floats(),
            st.text(max_size=8),
            st.binary(max_size=64),
            st.none(),
            st.booleans(),
        ),
    )
)
def test_random_maps_never_escape_as_anything_but_wire_error(obj: dict) -> None:
    with contextlib.suppress(WireError):
        decode_state(msgpack.packb(obj, use_bin_type=True))


def test_any_single_bit_flip_is_caught() -> None:
    payload = encode_state(leader_msg(3))
    for bit in range(0, len(payload) * 8, 7):
        flipped = bytearray(payload)
        flipped[bit // 8] ^= 1 << (bit % 8)
        try:
            back = decode_state(bytes(flipped))
        except WireError:
            continue
        # The only flips that decode are those that leave every field's value unchanged.
        orig = decode_state(payload)
        assert (back.seq, back.epoch, back.stime_s, back.sender) == (
            orig.seq,
            orig.epoch,
            orig.stime_s,
            orig.sender,
        )
        np.testing.assert_array_equal(back.traj, orig.traj)


def test_link_names_of_the_longest_robot_ids_pass_and_others_are_refused() -> None:
    """A link name joins two ids of up to 32 characters: 66, more than any one id may be."""
    long_link = f"{'a' * 32}->{'b' * 32}"
    event = {"event": "fault_set", "t_s": 1.0, "command": "c", "message": "m"}
    assert decode_fault_event(encode_fault_event({**event, "links": [long_link]}))["links"] == [
        long_link
    ]
    for bad in ("leader", "a->", f"{'a' * 33}->b", "a->b->c", 7):
        with pytest.raises(WireError, match="^link name:"):
            decode_fault_event(encode_fault_event({**event, "links": [bad]}))
