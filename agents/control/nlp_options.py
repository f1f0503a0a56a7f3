"""CasADi solver plugin and options of the MPC's NLP (``mpc.nlp_solver``): ``sqpmethod``
with the ``qrqp`` QP solver, quiet, a fixed iteration count per call (the real-time
iteration); or IPOPT, for comparison."""

from __future__ import annotations

QP_MAX_ITER = 50  # qrqp iterations per SQP step


def solver_plugin(solver: str) -> str:
    if solver == "sqp":
        return "sqpmethod"
    if solver == "ipopt":
        return "ipopt"
    raise ValueError(f"controller.solver: unknown solver {solver!r} (use 'sqp' or 'ipopt')")


def solver_options(solver: str, max_iter: int) -> dict:
    """``nlpsol`` options; ``max_iter`` SQP iterations per call (``sqp``)."""
    common = {"error_on_fail": False}
    if solver == "sqp":
        return {
            **common,
            "qpsol": "qrqp",
            "qpsol_options": {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": False,
                # A bound on the solve's time (the QPs are convex: see mpc.nlp_solver).
                "max_iter": QP_MAX_ITER,
            },
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "max_iter": max_iter,
            "tol_pr": 1e-7,
            "tol_du": 1e-7,
        }
    return {
        **common,
        "print_time": False,
        "ipopt": {
            "print_level": 0,
            "max_iter": 200,
            "tol": 1e-8,
            "warm_start_init_point": "yes",
            "sb": "yes",
        },
    }
