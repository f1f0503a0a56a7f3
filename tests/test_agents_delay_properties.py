"""Property tests: no message sequence can crash a delay strategy or corrupt its state."""

from __future__ import annotations

import math

import numpy as np
from delay_fixtures import PERIOD, leader_msg, params
from hypothesis import given, settings
from hypothesis import strategies as st

from synform.agents.delay import DELAY_MODES, Status, make_leader_source
from synform.agents.delay.msg_ring import RingSource
from synform.messages import Received

message = st.tuples(
    st.integers(0, 60),  # seq
    st.integers(0, 2),  # epoch
    st.floats(-1e6, 1e6),  # stime offset
)
instants = st.lists(st.lists(message, max_size=6), min_size=1, max_size=40)


@settings(max_examples=400, deadline=None)
@given(
    mode=st.sampled_from(DELAY_MODES),
    dmin=st.integers(0, 4),
    extra=st.integers(0, 6),
    inboxes=instants,
    clock=st.floats(-1e6, 1e6),
)
def test_any_sequence_yields_finite_estimates_and_consistent_buffers(
    mode: str, dmin: int, extra: int, inboxes: list, clock: float
) -> None:
    dmax = dmin + extra
    src = make_leader_source(mode, params(dmin, dmax, reach=dmax + 3))
    for r, inbox in enumerate(inboxes):
        recs = [
            Received(
                leader_msg(seq, rows=dmax + 1, stime_offset_s=off, epoch=ep), r * PERIOD + clock
            )
            for seq, ep, off in inbox
        ]
        est = src.tick(r, r * PERIOD + clock, recs)
        if est.state is not None:
            assert est.state.shape == (5,) and np.all(np.isfinite(est.state))
            assert est.status in (Status.FRESH, Status.PREDICTED)
            assert 0.0 <= est.ahead_steps <= dmax + 3
        else:
            assert est.status in (Status.WAITING, Status.STALE, Status.HOLD)
        if isinstance(src, RingSource) and est.status is Status.FRESH:
            assert est.seq == src.seq_at_idx - 1  # _advance already moved on
        assert all(isinstance(v, int) and v >= 0 for v in src.counters.values())
    assert not math.isnan(sum(src.counters.values()))
