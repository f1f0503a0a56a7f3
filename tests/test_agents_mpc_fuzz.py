"""The MPC under random states, references and obstacles: every instant returns finite
commands within the velocity and acceleration bounds from the current velocity, and an
instant that did not converge is a counted fallback or brake, never an exception."""

from __future__ import annotations

import math

import numpy as np
from fuzz_settings import fast
from hypothesis import given
from hypothesis import strategies as st

from synform.agents.control import fallback
from synform.agents.control.avoidance import object_params
from synform.agents.control.mpc import OUTCOMES, MpcController, MpcParams
from synform.messages import Sensed

PAPER = MpcParams()
SLOT = MpcParams(reference="slot", q_velocity=(0.5, 0.0))
CONTROLLERS = {"paper": MpcController(PAPER), "slot": MpcController(SLOT)}

err = st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi))
vel = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
sensed = st.lists(
    st.builds(
        Sensed,
        st.floats(-5, 5),
        st.floats(-5, 5),
        st.floats(0.0, 1.5),
        st.floats(-2, 2),
        st.floats(-2, 2),
    ),
    max_size=6,
)
instant = st.tuples(err, vel, st.floats(-math.pi, math.pi), sensed)


@fast(60)
@given(
    st.sampled_from(sorted(CONTROLLERS)),
    st.lists(instant, min_size=1, max_size=4),
    vel,
    st.floats(0.1, 3.0),
    st.floats(-math.pi, math.pi),
)
def test_every_instant_is_finite_within_bounds_and_counted(name, instants, lead, rho, phi) -> None:
    mpc = CONTROLLERS[name]
    p = mpc.params
    mpc.reset()
    before = dict(mpc.counters)
    v_max, dv_max = (p.v_max_mps, p.w_max_radps), (p.a_v_max_mps2 * 0.1, p.a_w_max_radps2 * 0.1)
    for error, current, heading, objs in instants:
        objects = object_params((0.0, 0.0, heading), objs, 0.2, p.safety_margin_m, p.avoid_slots)
        if name == "paper":
            sol = mpc.solve(error, current, lead, rho, phi, heading, objects)
        else:
            twists = np.tile([lead[0], 0.0, lead[1]], (p.horizon, 1))
            sol = mpc.track(error, current, twists, heading, objects)
        assert sol.outcome in OUTCOMES
        assert sol.commands.shape == (p.horizon, 2) and np.isfinite(sol.commands).all()
        assert fallback.feasible(sol.commands, current, v_max, dv_max), sol.status
    spent = {k: mpc.counters[k] - before[k] for k in before}
    assert spent["solver_unconverged"] == spent["solver_fallbacks"] + spent["solver_brakes"]
    assert spent["solver_unconverged"] <= len(instants)
