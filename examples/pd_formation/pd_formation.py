"""A distributed PD formation law on the slot error, as a synform controller plugin.

Each follower steers its handling point (``d`` ahead of its centre) onto where its slot's
handling point is (eq. 5: ``rho``/``phi`` behind its leader), with the slot's own velocity
as feed-forward, a proportional and a derivative term on the error, then the exact map from
a handling-point velocity to ``(v, w)`` and the robot's bounds. It predicts nothing: its
own followers get the default prediction (its command held over the horizon).
"""

from __future__ import annotations

import math

import numpy as np

from synform.api import ControllerSetup, ControlOutput, ControlView


def slot_point(leader_row: np.ndarray, rho: float, phi: float, d: float) -> np.ndarray:
    """The handling point of the slot behind ``leader_row`` ``(x, y, θ, v, ω)`` (eq. 5)."""
    x, y, th = leader_row[:3]
    return np.array(
        [
            x - rho * math.cos(phi + th) + d * math.cos(th),
            y - rho * math.sin(phi + th) + d * math.sin(th),
        ]
    )


class PdFormation:
    """``v, w`` from ``u = slot velocity + kp·e + kd·de/dt`` at the handling point."""

    def __init__(self, setup: ControllerSetup, kp: float = 0.5, kd: float = 0.2) -> None:
        if setup.leader_id is None:
            raise ValueError("PdFormation is for followers: the root needs a reference tracker")
        if not (math.isfinite(kp) and kp > 0.0):
            raise ValueError(f"kp must be a finite number > 0, not {kp!r}")
        if not (math.isfinite(kd) and kd >= 0.0):
            raise ValueError(f"kd must be a finite number >= 0, not {kd!r}")
        self.kp, self.kd = kp, kd
        self.previous: np.ndarray | None = None  # last instant's error, for the D term

    def control(self, view: ControlView) -> ControlOutput:
        dt, d = view.period_s, view.d_m
        rows = view.leader_rows  # the leader now and one period apart over the horizon
        target = slot_point(rows[0], view.rho_m, view.phi_rad, d)
        feed_forward = (slot_point(rows[1], view.rho_m, view.phi_rad, d) - target) / dt
        x, y, th = view.pose
        c, s = math.cos(th), math.sin(th)
        error = target - np.array([x + d * c, y + d * s])
        rate = np.zeros(2) if self.previous is None else (error - self.previous) / dt
        self.previous = error
        u = feed_forward + self.kp * error + self.kd * rate
        v = c * u[0] + s * u[1]  # the handling point moves with (v, d·w) in the body frame
        w = (-s * u[0] + c * u[1]) / d
        return ControlOutput(self._bounded(v, w, view))

    @staticmethod
    def _bounded(v: float, w: float, view: ControlView) -> tuple[float, float]:
        """Within the speed bounds, and within one period's acceleration of now."""
        b, (v0, w0), dt = view.bounds, view.velocity, view.period_s
        v = min(max(v, v0 - b.a_v_max_mps2 * dt, -b.v_max_mps), v0 + b.a_v_max_mps2 * dt)
        w = min(max(w, w0 - b.a_w_max_radps2 * dt, -b.w_max_radps), w0 + b.a_w_max_radps2 * dt)
        return min(v, b.v_max_mps), min(w, b.w_max_radps)
