"""Is an SQP iterate a solution? The first-order (KKT) conditions of the MPC's NLP, judged
from what every backend returns.

The compiled solver keeps no statistics, and CasADi's ``success`` of the interpreted one
judges against its own tolerances, so both are judged the same way, from the returned
``(w, λ_w, λ_g)`` alone: :func:`judged` appends the residuals to the solver as a fourth
output, so the compiled twin computes them in C (through CasADi's own call they cost more
than the solve). For ``min f(w)`` s.t. ``g(w) = 0``, ``lbw ≤ w ≤ ubw`` and the
Lagrangian ``L = f + λ_gᵀg + λ_wᵀw`` (CasADi's sign convention: ``λ_w > 0`` pushes against
an upper bound, ``λ_w < 0`` against a lower one):

    primal         max(‖g(w)‖∞, bound violation)
    dual           ‖∇f(w) + J_g(w)ᵀλ_g + λ_w‖∞                        (stationarity)
    complementary  max_i min(|λ_w,i|, distance of w_i to the bound λ_w,i pushes against)

The last is the usual min-function residual: zero exactly where each multiplier is zero or
its bound is active, with the right sign. Tolerances: docs/control.md, "Converged or safe".
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

# docs/control.md, "Converged or safe": why these values.
TOL_PRIMAL = 1e-6  # model defects [m, rad, m/s] and bound violations
TOL_COMMAND = 1e-3  # [m/s, rad/s]: how far a dual residual may move a command (dual_tolerance)
TOL_STEP = 1e-9  # a continuation that moves w less than this has stalled


def dual_tolerance(r: tuple[float, float], period_s: float) -> float:
    """The stationarity tolerance that moves no command by more than about ``TOL_COMMAND``:
    a residual ``ε`` in an acceleration's gradient shifts it by ``ε / 2r`` (the curvature
    of its cost ``r·a²``), its command by ``δ`` times that."""
    return max(2.0 * min(r) * TOL_COMMAND / period_s, 1e-9)


@dataclass(frozen=True, slots=True)
class Residuals:
    primal: float
    dual: float
    complementary: float

    @classmethod
    def of(cls, kkt: np.ndarray, w: np.ndarray) -> Residuals:
        """From a judged solver's ``kkt`` output; a non-finite iterate has NaN residuals
        (C's ``fmax`` would drop a NaN)."""
        if not np.isfinite(w).all():
            return cls(np.nan, np.nan, np.nan)
        primal, dual, complementary = kkt.tolist()
        return cls(primal, dual, complementary)

    def converged(self, tol_dual: float) -> bool:
        """All three within their tolerances (NaN never is); ``tol_dual`` also bounds the
        complementarity (a multiplier or its bound's distance)."""
        return bool(
            self.primal <= TOL_PRIMAL and self.dual <= tol_dual and self.complementary <= tol_dual
        )


def judged(solver: ca.Function, nlp: dict) -> ca.Function:
    """``solver`` (an ``nlpsol`` of ``nlp``, whose constraints are ``g = 0``) with a fourth
    output ``kkt``: the residuals ``(primal, dual, complementary)`` of the iterate it
    returns."""
    lam = ca.SX.sym("lam_g", nlp["g"].numel())
    grad = ca.gradient(nlp["f"] + ca.dot(lam, nlp["g"]), nlp["x"])
    kkt = ca.Function("kkt", [nlp["x"], nlp["p"], lam], [nlp["g"], grad])
    names = solver.name_in()
    ins = [ca.MX.sym(n, solver.sparsity_in(i)) for i, n in enumerate(names)]
    out = solver.call(dict(zip(names, ins, strict=True)))
    w, lam_w, lam_g, lbw, ubw = out["x"], out["lam_x"], out["lam_g"], ins[2], ins[3]
    g, grad_l = kkt(w, ins[1], lam_g)
    gap = ca.if_else(lam_w > 0, ubw - w, w - lbw)
    residuals = ca.vertcat(
        ca.fmax(ca.mmax(ca.fabs(g)), ca.mmax(ca.fmax(lbw - w, w - ubw))),
        ca.mmax(ca.fabs(grad_l + lam_w)),
        ca.mmax(ca.fmin(ca.fabs(lam_w), ca.fabs(gap))),
    )
    outs = ["x", "lam_x", "lam_g", "kkt"]
    return ca.Function(f"{solver.name()}_judged", ins, [w, lam_w, lam_g, residuals], names, outs)
