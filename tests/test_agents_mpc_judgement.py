"""Converged or safe: each MPC solve is judged by its KKT residuals; an unconverged one is
continued within the iteration budget, then replaced by the previous plan shifted while it
is feasible, else by braking; every case counted."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from synform.agents.control import fallback
from synform.agents.control.convergence import TOL_PRIMAL, Residuals, dual_tolerance, judged
from synform.agents.control.mpc import OUTCOMES, MpcController, MpcParams, judged_solver

P = MpcParams()
ARGS = ((1.0, 0.5, 0.2), (0.5, 0.0), (1.0, 0.1), 1.0, 0.5)
V_MAX = (P.v_max_mps, P.w_max_radps)
DV_MAX = (P.a_v_max_mps2 * P.period_s, P.a_w_max_radps2 * P.period_s)
N_W = 5 * (P.horizon + 1) + 2 * P.horizon


def _within_bounds(commands: np.ndarray, current: tuple[float, float]) -> bool:
    return fallback.feasible(commands, current, V_MAX, DV_MAX)


class Scripted:
    """A stand-in :data:`NlpSolve`: the real solver until told to return ``wild`` (an
    iterate far out of bounds with non-converged residuals), counting its calls."""

    def __init__(self) -> None:
        self.real = MpcController(P)._nlp
        self.wild: np.ndarray | None = None
        self.moving = True  # each call returns another wild iterate (no stall)
        self.calls = 0

    def __call__(self, inputs):
        self.calls += 1
        if self.wild is None:
            return self.real(inputs)
        moved = self.wild + self.calls if self.moving else self.wild.copy()
        return moved, inputs[6], inputs[7], np.array([1.0, 1.0, 0.0])


def _scripted() -> tuple[MpcController, Scripted]:
    s = Scripted()
    return MpcController(P, compiled=(lambda: s, "scripted")), s


def test_a_converged_solve_meets_the_kkt_tolerances_and_its_own_bounds() -> None:
    sol = MpcController(P).solve(*ARGS)
    assert sol.outcome == "converged" and sol.ok
    res = sol.status.split()
    assert float(res[3]) <= TOL_PRIMAL and float(res[5]) <= dual_tolerance(P.r, P.period_s)
    assert _within_bounds(sol.commands, ARGS[1])


def test_a_cold_far_start_is_continued_past_one_call_and_converges_within_the_budget() -> None:
    """Three SQP iterations do not solve it from zero; the budget's continuations do."""
    far = ((8.0, -6.0, 2.0), (0.0, 0.0), (1.0, 0.1), 1.0, math.pi / 6)
    one_call = MpcController(MpcParams(iter_budget=P.max_iter))
    assert one_call.solve(*far).outcome == "brake"  # nothing to fall back on yet
    assert one_call.counters["solver_unconverged"] == one_call.counters["solver_brakes"] == 1
    mpc = MpcController(P)
    sol = mpc.solve(*far)
    assert sol.ok and P.max_iter < sol.iterations <= P.iter_budget
    assert mpc.counters["solver_continued"] == 1 and mpc.counters["solver_unconverged"] == 0


def test_unconverged_falls_back_to_the_previous_plan_shifted_one_period() -> None:
    mpc, s = _scripted()
    first = mpc.solve(*ARGS)
    assert first.ok
    s.wild = np.random.default_rng(3).normal(0.0, 10.0, N_W)
    s.calls = 0
    now = (float(first.commands[0, 0]), float(first.commands[0, 1]))  # what the robot applied
    sol = mpc.solve(ARGS[0], now, *ARGS[2:])
    assert sol.outcome == "fallback" and not sol.ok
    np.testing.assert_array_equal(sol.commands, fallback.shifted(first.commands))
    assert s.calls == P.iter_budget // P.max_iter  # the whole budget was tried
    assert mpc.counters == {
        "solver_unconverged": 1,
        "solver_fallbacks": 1,
        "solver_brakes": 0,
        "solver_continued": 1,
    }


def test_a_stalled_continuation_stops_before_the_budget() -> None:
    """A call that leaves the iterate where it was (step below TOL_STEP) ends the instant."""
    mpc, s = _scripted()
    mpc.solve(*ARGS)
    s.wild, s.moving, s.calls = np.full(N_W, 50.0), False, 0
    mpc.solve(*ARGS)
    assert s.calls == 2  # the first wild iterate, then one that did not move


def test_the_fallback_expires_with_its_horizon_then_brakes() -> None:
    mpc, s = _scripted()
    plan = mpc.solve(*ARGS).commands
    s.wild = np.full(N_W, 50.0)
    outcomes = []
    for _ in range(P.horizon + 2):
        sol = mpc.solve(ARGS[0], tuple(plan[0]), *ARGS[2:])
        outcomes.append(sol.outcome)
        plan = sol.commands
        assert _within_bounds(sol.commands, tuple(plan[0])) or sol.outcome == "brake"
    assert outcomes[: P.horizon - 1] == ["fallback"] * (P.horizon - 1)
    assert set(outcomes[P.horizon - 1 :]) == {"brake"}


def test_a_plan_infeasible_from_the_current_velocity_is_not_used_it_brakes() -> None:
    """The robot was stopped meanwhile (e.g. a blind tick braked): the old plan's first
    command is more than one period's acceleration away."""
    mpc, s = _scripted()
    first = mpc.solve(ARGS[0], (1.5, 0.0), *ARGS[2:])
    assert first.ok and first.commands[1, 0] > DV_MAX[0]
    s.wild = np.full(N_W, 50.0)
    sol = mpc.solve(ARGS[0], (0.0, 0.0), *ARGS[2:])
    assert sol.outcome == "brake"
    np.testing.assert_array_equal(sol.commands, 0.0)
    assert mpc.counters["solver_brakes"] == 1 and mpc.counters["solver_fallbacks"] == 0


def test_braking_decelerates_at_the_bounds_to_a_stop() -> None:
    got = fallback.brake((1.2, -0.7), DV_MAX, 4)
    np.testing.assert_allclose(got, [[0.7, -0.2], [0.2, 0.0], [0.0, 0.0], [0.0, 0.0]])
    assert _within_bounds(got, (1.2, -0.7))


@pytest.mark.parametrize(
    ("plan", "ok"),
    [
        ([[0.5, 0.0], [0.9, 0.4]], True),
        ([[0.5, 0.0], [1.1, 0.0]], False),  # Δv beyond a_max·δ
        ([[2.0 + 1e-3, 0.0]], False),  # beyond v_max (from a current velocity near it)
        ([[0.5, math.nan]], False),
    ],
)
def test_feasibility_checks_every_bound_and_rejects_nan(plan, ok) -> None:
    current = (0.5, 0.0) if plan[0][0] < 1.0 else (1.9, 0.0)
    assert fallback.feasible(np.array(plan), current, V_MAX, DV_MAX) is ok


def _toy(max_iter: int) -> ca.Function:
    """min (x0 − 1)⁴ + x1² s.t. x1 − x0² = 0, x0 ≤ 0.5: the bound is active at the solution
    (x0 = 0.5, x1 = 0.25), so its multiplier and its sign are checked too."""
    x = ca.SX.sym("x", 2)
    nlp = {"x": x, "p": ca.SX.sym("p", 0), "f": (x[0] - 1) ** 4 + x[1] ** 2, "g": x[1] - x[0] ** 2}
    quiet = {"print_iter": False, "print_header": False, "print_info": False}
    opts = {"qpsol": "qrqp", "max_iter": max_iter, "print_time": False, "print_header": False,
            "print_iteration": False, "print_status": False, "qpsol_options": quiet}  # fmt: skip
    return judged(ca.nlpsol("toy", "sqpmethod", nlp, opts), nlp)


def _toy_residuals(max_iter: int) -> tuple[np.ndarray, Residuals]:
    out = _toy(max_iter)(x0=[-2.0, 3.0], lbx=[-np.inf] * 2, ubx=[0.5, np.inf], lbg=0, ubg=0)
    w = np.asarray(out["x"]).ravel()
    return w, Residuals.of(np.asarray(out["kkt"]).ravel(), w)


def test_the_residuals_tell_a_solution_from_an_iterate_cut_short() -> None:
    w, res = _toy_residuals(50)
    np.testing.assert_allclose(w, [0.5, 0.25], atol=1e-8)
    assert max(res.primal, res.dual, res.complementary) < 1e-8  # the bound's λ > 0 counted
    _, early = _toy_residuals(1)
    assert not early.converged(1e-3) and early.primal + early.dual > 1e-3
    assert not Residuals(1e-3, 0.0, 0.0).converged(1.0)
    assert not Residuals(0.0, 2.0, 0.0).converged(1.0)
    assert not Residuals(0.0, 0.0, 2.0).converged(1.0)
    assert not Residuals.of(np.zeros(3), np.array([0.0, math.nan])).converged(1.0)


def test_interpreted_and_compiled_twins_judge_alike() -> None:
    """The judged function is what both run: the interpreted solver's status is the same
    judgement a compiled one makes (tests/test_assembly_solver_cache.py compiles it)."""
    assert judged_solver(P).name_out() == ["x", "lam_x", "lam_g", "kkt"]


def test_outcomes_are_the_three_named() -> None:
    assert OUTCOMES == ("converged", "fallback", "brake")
