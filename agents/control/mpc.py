"""Receding-horizon controller of Fig. 5, in CasADi: accelerations are the inputs.

State ``(e_x, e_y, e_θ, v_i, ω_i)``, controls ``(a_v, a_ω)``; the parameters start with the
current state and the robot's heading, and the sensed objects come last. Where the robot will
be, for collision avoidance, follows from its predicted error and the reference frame's path
(``agents.control.avoidance``), so avoiding adds no states. Two references
(``MpcParams.reference``, docs/control.md): ``"paper"`` has Fig. 5's parameters
``(v_j, ω_j, ρ_d, φ_d, d)`` for the whole horizon and eq. 11 as the model; ``"slot"`` has
the slot's ``(v_s, u_s, ω_s)`` for every period, the moving-frame error rates as the model,
and also weighs the command's deviation from the slot's velocity.

Discretised so that it matches what the robot really does (zero-order-hold velocity
commands): over period k the robot applies ``c_k = (v_k + a_v,k·δ, ω_k + a_ω,k·δ)``, which
becomes the next velocity state, and the error evolves by the model under ``c_k`` (one RK4
step). So ``|Δv|/δ = |a_v| ≤ a_v_max`` holds exactly for the commands sent.
Fig. 5 puts the R weights on ``W(0,0)``: a typo; they weigh the accelerations here.

The NLP is solved by CasADi's ``sqpmethod`` with the ``qrqp`` QP solver, warm-started
from the previous solution shifted by one period, ``max_iter`` iterations per call (the
real-time iteration), with a Gauss-Newton Hessian for the avoidance penalty (or IPOPT, for
comparison). Each result is judged by its KKT residuals (``convergence``); one that has not
converged is continued from its iterate, ``max_iter`` iterations at a time, up to
``iter_budget`` iterations per instant. Still not converged: the previous plan shifted by
one period while it is feasible, else braking within the bounds (``fallback``), counted.
The shell may hand the controller a compiled twin of :func:`judged_solver`
(``synform.assembly.solver_cache``), as a factory of :data:`NlpSolve` calls; the core itself
never compiles or loads a library.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from synform.agents.control import fallback, terminal
from synform.agents.control.avoidance import (
    NO,
    avoidance_gaps,
    frame_path,
    object_params,
    own_position,
)
from synform.agents.control.convergence import TOL_STEP, Residuals, dual_tolerance, judged
from synform.agents.control.nlp_options import solver_options, solver_plugin
from synform.agents.tracking_error import error_rates, frame_error_rates, slot_velocity

NX, NU = 5, 2  # states (e_x, e_y, e_θ, v, ω), controls
N_OWN = NX + 1  # parameters x0 and the robot's heading θ_i
NP_PAPER = 5  # parameters after the own ones: v_j, ω_j, ρ_d, φ_d, d
NP_STAGE = 3  # slot reference: after the own ones and d, (v_s, u_s, ω_s) for each period


@dataclass(frozen=True)
class MpcParams:
    horizon: int = 10  # N steps of one period each
    period_s: float = 0.1  # δ [s]
    d_m: float = 0.2  # handling-point distance d [m]
    q: tuple[float, float, float] = (0.8, 0.8, 0.4)  # weights on e_x, e_y, e_θ (eq. 30)
    r: tuple[float, float] = (0.2, 0.2)  # weights on a_v, a_ω (eq. 30)
    q_terminal: tuple[float, float, float] = (1.0, 1.0, 1.0)  # WN of Fig. 5 ("identity")
    terminal: str = "identity"  # "identity": Fig. 5's WN; "lqr": the DARE's cost-to-go
    terminal_twist: tuple[float, float] = (1.0, 0.0)  # "lqr": the reference it is designed at
    v_max_mps: float = 2.0
    w_max_radps: float = 2.0
    a_v_max_mps2: float = 5.0
    a_w_max_radps2: float = 5.0
    solver: str = "sqp"  # "sqp" (sqpmethod + qrqp) or "ipopt"
    max_iter: int = 3  # SQP iterations per solver call (real-time iteration)
    iter_budget: int = 24  # SQP iterations per instant: unconverged calls continue up to it
    reference: str = "paper"  # "paper": eq. 5's pose (leader's heading); "slot": its own path
    q_velocity: tuple[float, float] = (0.0, 0.0)  # slot: weights on v - v_s, ω - ω_s
    avoid_slots: int = 4  # sensed objects the controller keeps its distance from
    safety_margin_m: float = 0.3  # wanted surface-to-surface distance
    avoid_weight: float = 200.0  # penalty weight of the soft safety distance
    avoid_horizon_s: float = 1.0  # the penalty covers the horizon's first periods up to this


# One judged NLP solve (:func:`judged_solver`): CasADi's nlpsol inputs in their order (x0,
# p, lbx, ubx, lbg, ubg, lam_x0, lam_g0) to (x, lam_x, lam_g, kkt), as flat float arrays the
# caller may keep.
NLP_OUT = ("x", "lam_x", "lam_g", "kkt")
Arrays4 = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
NlpSolve = Callable[[Sequence[np.ndarray]], Arrays4]


def casadi_nlp(fn: ca.Function) -> Callable[[], NlpSolve]:
    """A factory of :data:`NlpSolve` calls through CasADi's own ``Function`` call."""

    names = fn.name_in()

    def solve(inputs: Sequence[np.ndarray]) -> Arrays4:
        res = fn.call(dict(zip(names, inputs, strict=True)))
        return tuple(res[k].full().ravel() for k in NLP_OUT)  # type: ignore[return-value]

    return lambda: solve


OUTCOMES = ("converged", "fallback", "brake")


@dataclass(frozen=True, slots=True)
class MpcSolution:
    commands: np.ndarray  # (N, 2): velocity command applied over each period, within bounds
    errors: np.ndarray  # (N + 1, 3): predicted tracking error (of the solver's last iterate)
    solve_ms: float | None  # wall time of the solve, when the caller passed a timer
    outcome: str  # OUTCOMES: the solution, the previous plan shifted, or braking
    status: str  # the judgement: iterations and KKT residuals
    iterations: int  # SQP iterations spent this instant

    @property
    def ok(self) -> bool:
        """The solver converged (``commands`` is its solution)."""
        return self.outcome == "converged"


def _paper_rates(e: ca.SX, v: ca.SX, w: ca.SX, par: ca.SX) -> ca.SX:
    """Eq. 11; ``par = (v_j, ω_j, ρ_d, φ_d, d)``."""
    args = [par[i] for i in range(NP_PAPER)]
    return ca.vertcat(*error_rates(e[0], e[1], e[2], v, w, *args, sin=ca.sin, cos=ca.cos))


def _slot_rates(e: ca.SX, v: ca.SX, w: ca.SX, par: ca.SX) -> ca.SX:
    """The slot reference's error dynamics; ``par = (v_s, u_s, ω_s, d)``."""
    args = [par[i] for i in range(NP_STAGE + 1)]
    return ca.vertcat(*frame_error_rates(e[0], e[1], e[2], v, w, *args, sin=ca.sin, cos=ca.cos))


def _discrete_model(p: MpcParams, rates: Callable, n_par: int) -> ca.Function:
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    par = ca.SX.sym("par", n_par)
    dt = p.period_s
    v_new = x[3] + u[0] * dt
    w_new = x[4] + u[1] * dt

    def f(e: ca.SX) -> ca.SX:
        return rates(e, v_new, w_new, par)

    e = x[:3]
    k1 = f(e)
    k2 = f(e + 0.5 * dt * k1)
    k3 = f(e + 0.5 * dt * k2)
    k4 = f(e + dt * k3)
    e_next = e + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("step", [x, u, par], [ca.vertcat(e_next, v_new, w_new)])


def n_params(p: MpcParams) -> int:
    """Length of the NLP's parameter vector for ``p.reference``, the objects included."""
    own = N_OWN + NP_PAPER if p.reference == "paper" else N_OWN + 1 + NP_STAGE * p.horizon
    return own + NO * p.avoid_slots


@functools.lru_cache(maxsize=8)
def _problem(p: MpcParams) -> tuple[dict, dict]:
    """Fig. 5's NLP for ``p`` (an ``nlpsol`` problem dict) and its solver options."""
    n = p.horizon
    xs = ca.SX.sym("X", NX, n + 1)
    us = ca.SX.sym("U", NU, n)
    par = ca.SX.sym("P", n_params(p))
    if p.reference == "paper":
        step = _discrete_model(p, _paper_rates, NP_PAPER)
        stages = [par[N_OWN : N_OWN + NP_PAPER]] * n
        v_j, w_j, rho, phi, d = (par[N_OWN + i] for i in range(NP_PAPER))
        twists = [ca.vertcat(*slot_velocity(v_j, w_j, rho, phi, ca.sin, ca.cos), w_j)] * n
    elif p.reference == "slot":
        step = _discrete_model(p, _slot_rates, NP_STAGE + 1)
        d, first = par[N_OWN], N_OWN + 1
        twists = [par[first + NP_STAGE * k : first + NP_STAGE * (k + 1)] for k in range(n)]
        stages = [ca.vertcat(twists[k], d) for k in range(n)]
    else:
        raise ValueError(f"controller.reference: unknown {p.reference!r} (use 'paper' or 'slot')")
    q, r, qn, qv = (
        np.sqrt(np.asarray(w, dtype=float)) for w in (p.q, p.r, p.q_terminal, p.q_velocity)
    )
    frames = frame_path(par[:3], par[NX], d, twists, p.period_s)
    objects = par[n_params(p) - NO * p.avoid_slots :]
    track, avoid = [], []  # residuals: the cost is the sum of their squares
    # Objects are predicted at constant velocity, and an active penalty slows the SQP to
    # linear convergence: far ahead both cost more than they tell (docs/obstacles.md).
    avoid_steps = max(1, round(p.avoid_horizon_s / p.period_s))
    g = [xs[:, 0] - par[:NX]]
    for k in range(n):
        track += [q * xs[:3, k], r * us[:, k]]
        if p.reference == "slot":  # the command c_k against the slot's (v_s, ω_s)
            track.append(qv * (xs[3:, k + 1] - stages[k][[0, 2]]))
        g.append(xs[:, k + 1] - step(xs[:, k], us[:, k], stages[k]))
        if k < avoid_steps:
            px, py = own_position(xs[:3, k + 1], frames[k + 1], d)
            gaps = avoidance_gaps(px, py, k + 1, objects, p.period_s, p.avoid_slots)
            avoid.append(np.sqrt(p.avoid_weight) * ca.fmax(gaps, 0))
    track.append(_terminal_residual(p, xs[:, n], twists[n - 1], qn))
    w = ca.vertcat(ca.vec(xs), ca.vec(us))
    track, avoid, g = ca.vertcat(*track), ca.vertcat(*avoid), ca.vertcat(*g)
    nlp = {"x": w, "f": ca.sumsqr(track) + ca.sumsqr(avoid), "g": g, "p": par}
    opts = solver_options(p.solver, p.max_iter)
    if p.solver == "sqp":
        # The Hessian of the Lagrangian, except that the avoidance penalty's part is its
        # Gauss-Newton term (positive semidefinite): the exact one is indefinite wherever a
        # penalty is active, and the QP then wanders.
        sigma, lam = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
        jac = ca.jacobian(avoid, w)
        hess = ca.hessian(sigma * ca.sumsqr(track) + ca.dot(lam, g), w)[0]
        hess += 2 * sigma * ca.mtimes(jac.T, jac)
        opts["hess_lag"] = ca.Function(
            "nlp_hess_l", [w, par, sigma, lam], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"]
        )
    return nlp, opts


@functools.lru_cache(maxsize=8)
def nlp_solver(p: MpcParams) -> ca.Function:
    """The interpreted NLP solver for ``p``; built once per process and parameter set
    (robots with the same parameters share it: warm starts live in each controller)."""
    nlp, opts = _problem(p)
    name = "mpc" if p.reference == "paper" else f"mpc_{p.reference}"
    return ca.nlpsol(name, solver_plugin(p.solver), nlp, opts)


@functools.lru_cache(maxsize=8)
def judged_solver(p: MpcParams) -> ca.Function:
    """:func:`nlp_solver` with the KKT residuals of its result (``convergence.judged``):
    what the controller calls, interpreted or compiled."""
    return judged(nlp_solver(p), _problem(p)[0])


def _terminal_residual(p: MpcParams, x_n: ca.SX, twist: ca.SX, qn: np.ndarray) -> ca.SX:
    """The terminal cost's residual (its square is the cost): Fig. 5's ``WN`` on the error,
    or the LQR cost-to-go ``zᵀPz`` of ``z = (e, v − v_r, ω − ω_r)``, ``r`` the last period's
    reference."""
    if p.terminal == "identity":
        return qn * x_n[:3]
    if p.terminal == "lqr":
        z = ca.vertcat(x_n[:3], x_n[3] - twist[0], x_n[4] - twist[2])
        return ca.mtimes(np.linalg.cholesky(terminal_weight(p)).T, z)
    raise ValueError(f"controller.terminal: unknown {p.terminal!r} (use 'identity' or 'lqr')")


@functools.lru_cache(maxsize=8)
def terminal_weight(p: MpcParams) -> np.ndarray:
    """``P`` of the DARE for the NLP's stage cost, linearised at ``p.terminal_twist``
    (``terminal``)."""
    step = _discrete_model(p, _slot_rates, NP_STAGE + 1)
    v_r, w_r = terminal.design_twist(*p.terminal_twist)
    a, b = terminal.linearized(step, v_r, w_r, p.d_m)
    qv = p.q_velocity if p.reference == "slot" else (0.0, 0.0)
    return terminal.dare(a, b, np.diag([*p.q, *qv]), np.diag(p.r))


class MpcController:
    """One controller per robot, reused every period.

    ``timer`` (e.g. ``time.perf_counter``) is injected by the shell that wants solve times;
    the controller itself never reads a clock (its iteration budget is a count, so the sim
    stays deterministic). ``compiled`` is a ``(factory, description)`` pair whose factory
    makes the :data:`NlpSolve` that stands in for :func:`judged_solver` (same problem, compiled
    by the shell); each controller makes its own (its own workspace). ``counters`` are
    cumulative: ``solver_unconverged`` (instants whose budget ended unconverged),
    ``solver_fallbacks`` and ``solver_brakes`` (what was applied instead),
    ``solver_continued`` (instants that needed more than one call).
    """

    def __init__(
        self,
        params: MpcParams,
        timer: Callable[[], float] | None = None,
        compiled: tuple[Callable[[], NlpSolve], str] | None = None,
    ) -> None:
        self.params = p = params
        self._timer = timer
        n = p.horizon
        if compiled is None:
            self._nlp = casadi_nlp(judged_solver(p))()
            self.backend = f"{p.solver} interpreted"
        else:
            make, self.backend = compiled
            self._nlp = make()
        self._tol_dual = dual_tolerance(p.r, p.period_s)
        self._calls = max(1, -(-max(p.iter_budget, p.max_iter) // p.max_iter))
        self.counters = dict.fromkeys(
            ("solver_unconverged", "solver_fallbacks", "solver_brakes", "solver_continued"), 0
        )

        inf = np.inf
        x_lo = np.tile([-inf, -inf, -inf, -p.v_max_mps, -p.w_max_radps], (n + 1, 1))
        x_hi = -x_lo
        x_lo[0, 3:], x_hi[0, 3:] = -inf, inf  # the current velocity is given, not bounded
        u_hi = np.tile([p.a_v_max_mps2, p.a_w_max_radps2], (n, 1))
        self._lbw = np.concatenate([x_lo.ravel(), -u_hi.ravel()])
        self._ubw = np.concatenate([x_hi.ravel(), u_hi.ravel()])
        self._v_max = (p.v_max_mps, p.w_max_radps)
        self._dv_max = (p.a_v_max_mps2 * p.period_s, p.a_w_max_radps2 * p.period_s)
        self._g0 = np.zeros(NX * (n + 1))
        self._nx_all = NX * (n + 1)
        self._w0 = np.zeros(self._nx_all + NU * n)
        self._w_init = np.empty_like(self._w0)  # the shifted warm start, reused every solve
        self._lam_w = np.zeros(self._w0.size)
        self._lam_g = np.zeros(self._nx_all)
        self._no_objects = object_params((0.0, 0.0, 0.0), (), 0.0, 0.0, p.avoid_slots)
        self._plan: np.ndarray | None = None  # the commands last applied (a solution's)
        self._plan_age = 0  # periods since that plan was solved

    def reset(self) -> None:
        """Forget the warm start and the last plan (after a jump in the problem, e.g. a new
        leader epoch)."""
        self._w0[:] = 0.0
        self._lam_w = np.zeros(self._w0.size)
        self._lam_g = np.zeros(self._nx_all)
        self._plan = None

    def solve(
        self,
        error: tuple[float, float, float],
        own_velocity: tuple[float, float],
        leader_velocity: tuple[float, float],
        rho_d: float,
        phi_d: float,
        heading_rad: float = 0.0,
        objects: np.ndarray | None = None,
    ) -> MpcSolution:
        """Fig. 5's problem (the paper's reference) from the current error and velocity;
        ``objects`` are the sensed objects' slots (``avoidance.object_params``)."""
        p = self.params
        assert p.reference == "paper", "the slot reference is solved by track()"
        own = (*error, *own_velocity, heading_rad, *leader_velocity, rho_d, phi_d, p.d_m)
        return self._solve(np.array(own), objects)

    def track(
        self,
        error: tuple[float, float, float],
        own_velocity: tuple[float, float],
        twists: np.ndarray,
        heading_rad: float = 0.0,
        objects: np.ndarray | None = None,
    ) -> MpcSolution:
        """The slot reference: ``error`` against the slot's pose, ``twists`` the slot's
        ``(v_s, u_s, ω_s)`` over each of the N periods (``slot_twists``)."""
        p = self.params
        assert p.reference == "slot", "the paper's reference is solved by solve()"
        assert twists.shape == (p.horizon, NP_STAGE)
        own = (*error, *own_velocity, heading_rad, p.d_m)
        return self._solve(np.concatenate((own, twists.ravel())), objects)

    def _warm_start(self, par: np.ndarray) -> np.ndarray:
        """The previous iterate shifted one period; its first state is ``x0``."""
        p, n = self.params, self.params.horizon
        w0, prev, nx = self._w_init, self._w0, self._nx_all
        w0[:NX] = par[:NX]
        w0[NX : NX * n] = prev[2 * NX : nx]  # states 2..N
        w0[NX * n : nx] = prev[NX * n : nx]  # state N again
        w0[nx : nx + NU * (n - 1)] = prev[nx + NU :]  # controls 1..N-1
        w0[nx + NU * (n - 1) :] = prev[-NU:]  # control N-1 again
        # The velocities those controls give from the current one: the warm start satisfies
        # the (linear) velocity dynamics, which an iterate cut short then still does.
        states = w0[:nx].reshape(n + 1, NX)
        states[1:, 3:] = states[0, 3:] + np.cumsum(w0[nx:].reshape(n, NU), axis=0) * p.period_s
        return w0

    def _solve(self, own: np.ndarray, objects: np.ndarray | None) -> MpcSolution:
        """One instant; ``own`` starts with ``x0 = (e, v_i, ω_i)`` and ``θ_i``."""
        p = self.params
        n = p.horizon
        par = np.concatenate((own, self._no_objects if objects is None else objects))
        current = (float(par[3]), float(par[4]))
        w, lam_w, lam_g = self._warm_start(par), self._lam_w, self._lam_g
        t0 = self._timer() if self._timer is not None else None
        calls = 0
        while calls < self._calls:
            w_in, calls = w, calls + 1
            w, lam_w, lam_g, kkt = self._nlp(
                (w_in, par, self._lbw, self._ubw, self._g0, self._g0, lam_w, lam_g)
            )
            res = Residuals.of(kkt, w)
            commands = w[: self._nx_all].reshape(n + 1, NX)[1:, 3:]
            done = res.converged(self._tol_dual) and fallback.feasible(
                commands, current, self._v_max, self._dv_max
            )
            step = float(np.abs(w - w_in).max())
            if done or not step > TOL_STEP:  # converged, stalled, or not finite
                break
        solve_ms = None if t0 is None else 1e3 * (self._timer() - t0)  # type: ignore[misc]
        iterations = calls * p.max_iter
        self.counters["solver_continued"] += calls > 1
        if np.isfinite(w).all():  # the next warm start, converged or not (real-time iteration)
            self._w0, self._lam_w, self._lam_g = w, lam_w, lam_g
        else:
            self.reset()
        status = (
            f"{iterations} it, primal {res.primal:.1e} dual {res.dual:.1e} "
            f"compl {res.complementary:.1e}"
        )
        if done:
            outcome, plan, self._plan_age = "converged", commands.copy(), 0
        else:
            self.counters["solver_unconverged"] += 1
            outcome, plan = self._instead(current)
        self._plan = plan
        xs = w[: self._nx_all].reshape(n + 1, NX)
        return MpcSolution(plan, xs[:, :3].copy(), solve_ms, outcome, status, iterations)

    def _instead(self, current: tuple[float, float]) -> tuple[str, np.ndarray]:
        """The previous plan shifted one period while it is feasible and not past its
        horizon, else braking (docs/control.md, "Converged or safe")."""
        p = self.params
        if self._plan is not None and self._plan_age + 1 < p.horizon:
            plan = fallback.shifted(self._plan)
            if fallback.feasible(plan, current, self._v_max, self._dv_max):
                self._plan_age += 1
                self.counters["solver_fallbacks"] += 1
                return "fallback", plan
        self.counters["solver_brakes"] += 1
        return "brake", fallback.brake(current, self._dv_max, p.horizon)
