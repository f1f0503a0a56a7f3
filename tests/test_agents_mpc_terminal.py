"""The terminal cost from the error dynamics: the DARE's solution is the LQR's cost-to-go,
and it decreases along the LQR's closed loop (a control Lyapunov function near the
reference)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synform.agents.control import terminal
from synform.agents.control.mpc import (
    NP_STAGE,
    MpcController,
    MpcParams,
    _discrete_model,
    _slot_rates,
    terminal_weight,
)

LQR = MpcParams(terminal="lqr", terminal_twist=(1.5, 0.1))
STEP = _discrete_model(LQR, _slot_rates, NP_STAGE + 1)
Q, R = np.diag([*LQR.q, 0.0, 0.0]), np.diag(LQR.r)


def test_the_dare_solution_satisfies_the_riccati_equation_and_is_positive_definite() -> None:
    a, b = terminal.linearized(STEP, 1.5, 0.1, LQR.d_m)
    p = terminal.dare(a, b, Q, R)
    riccati = Q + a.T @ p @ a - a.T @ p @ b @ np.linalg.solve(R + b.T @ p @ b, b.T @ p @ a)
    np.testing.assert_allclose(riccati, p, rtol=1e-8, atol=1e-8)
    assert np.linalg.eigvalsh(p).min() > 0
    np.testing.assert_allclose(p, terminal_weight(LQR))  # what the NLP weighs z_N with


def test_the_terminal_cost_falls_by_the_stage_cost_along_the_lqr_closed_loop() -> None:
    a, b = terminal.linearized(STEP, 1.5, 0.1, LQR.d_m)
    p = terminal.dare(a, b, Q, R)
    k = terminal.lqr_gain(a, b, p, R)
    z = np.array([0.3, -0.2, 0.1, 0.2, -0.1])
    for _ in range(150):
        u = -k @ z
        nxt = a @ z + b @ u
        assert nxt @ p @ nxt - z @ p @ z == pytest.approx(-(z @ Q @ z + u @ R @ u), abs=1e-9)
        z = nxt
    assert np.abs(z).max() < 1e-3


def test_near_the_reference_it_also_falls_along_the_nonlinear_model() -> None:
    """The same law on the model itself (the RK4 step of the error rates), from 5 cm off."""
    v_r, w_r = 1.5, 0.1
    a, b = terminal.linearized(STEP, v_r, w_r, LQR.d_m)
    p = terminal.dare(a, b, Q, R)
    k = terminal.lqr_gain(a, b, p, R)
    ref, x = np.array([0, 0, 0, v_r, w_r]), np.array([0.05, -0.04, 0.03, v_r, w_r])
    par = np.array([v_r, 0.0, w_r, LQR.d_m])
    for _ in range(150):
        z = x - ref
        x = np.asarray(STEP(x, -k @ z, par)).ravel()
        assert (x - ref) @ p @ (x - ref) < z @ p @ z
    assert np.abs(x - ref).max() < 1e-3


def test_a_unicycle_at_rest_has_no_lqr_so_the_design_speed_has_a_floor() -> None:
    a, b = terminal.linearized(STEP, 0.0, 0.0, LQR.d_m)
    with pytest.raises(ValueError, match="controller.terminal"):
        terminal.dare(a, b, Q, R)
    assert terminal.design_twist(0.0, 0.3) == (terminal.MIN_DESIGN_SPEED_MPS, 0.3)
    assert terminal.design_twist(-0.05, 0.0) == (-terminal.MIN_DESIGN_SPEED_MPS, 0.0)
    still = dataclasses.replace(LQR, terminal_twist=(0.0, 0.0))
    assert np.isfinite(terminal_weight(still)).all()


@pytest.mark.parametrize("reference", ["paper", "slot"])
def test_the_lqr_terminal_cost_solves_both_references(reference: str) -> None:
    p = dataclasses.replace(LQR, reference=reference, q_velocity=(0.5, 0.0))
    mpc = MpcController(p)
    if reference == "paper":
        sol = mpc.solve((1.0, 0.5, 0.2), (0.5, 0.0), (1.0, 0.1), 1.0, 0.5)
    else:
        sol = mpc.track((1.0, 0.5, 0.2), (0.5, 0.0), np.tile([1.5, 0.0, 0.1], (p.horizon, 1)))
    assert sol.ok


def test_an_unknown_terminal_is_named() -> None:
    with pytest.raises(ValueError, match="controller.terminal"):
        MpcController(dataclasses.replace(LQR, terminal="magic"))
