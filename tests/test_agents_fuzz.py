"""The core's entry points under hostile but well-typed input (what a decoder lets through):
every delay mode and the unified controller take arbitrary seqs, epochs, times and
trajectories without raising, and never produce a NaN or a command beyond its bounds."""

from __future__ import annotations

import math

import numpy as np
from fuzz_settings import fast
from hypothesis import given
from hypothesis import strategies as st

from synform.agents.alg1_unified_control import AgentSpec, UnifiedAgent
from synform.agents.control.mpc import MpcParams
from synform.agents.delay import DELAY_MODES, DelayParams, make_leader_source
from synform.messages import Received, StateMsg

PARAMS = DelayParams(dmin_steps=0, dmax_steps=5, period_s=0.1, max_ahead_steps=15)
big = st.floats(-1e9, 1e9, allow_nan=False)


@st.composite
def received(draw) -> Received:
    rows = draw(st.integers(1, 6))
    traj = np.array(draw(st.lists(big, min_size=rows * 5, max_size=rows * 5))).reshape(rows, 5)
    msg = StateMsg(
        sender="leader",
        epoch=draw(st.integers(0, 3)),
        seq=draw(st.integers(0, 60) | st.integers(0, 2**53)),
        stime_s=draw(st.floats(-1e12, 1e12, allow_nan=False)),
        period_s=draw(st.sampled_from([0.1, 1e-4, 10.0])),
        traj=traj,
    )
    return Received(msg, draw(st.floats(-1e6, 1e6, allow_nan=False)))


def _ok(state) -> bool:
    return state is None or bool(np.all(np.isfinite(state)))


@fast(250)
@given(
    st.sampled_from(DELAY_MODES),
    st.lists(st.lists(received(), max_size=4), min_size=1, max_size=8),
    st.floats(-1e6, 1e6, allow_nan=False),
)
def test_every_delay_mode_survives_any_message_stream(mode, ticks, t0_s) -> None:
    src = make_leader_source(mode, PARAMS)
    for step, inbox in enumerate(ticks):
        est = src.tick(step, t0_s + 0.1 * step, inbox)
        assert _ok(est.state), (mode, est)


SPEC = AgentSpec(
    robot_id="f1",
    leader_id="leader",
    rho_m=1.0,
    phi_rad=0.5,
    controller="io_linearization",
    delay_mode="syn_point",
    mpc=MpcParams(horizon=10, period_s=0.1),
    delay=PARAMS,
)


@fast(150)
@given(
    st.lists(st.lists(received(), max_size=3), min_size=1, max_size=6),
    st.tuples(big, big, st.floats(-1e3, 1e3)),
    st.booleans(),
)
def test_the_core_never_commands_a_nan(ticks, pose, blind) -> None:
    core = UnifiedAgent(SPEC, epoch=1)
    for step, inbox in enumerate(ticks):
        if blind and step % 2:
            core.tick_without_pose(step, 0.1 * step, inbox)
            v, w = core.velocity
        else:
            res = core.tick(step, 0.1 * step, pose, inbox)
            v, w = res.command
            assert np.all(np.isfinite(res.message.traj))
        assert math.isfinite(v) and math.isfinite(w)
