"""A constant-velocity Kalman filter over the leader's received states, as a synform
leader estimator plugin (the role of the delay modes).

Every message's current row (the leader's state at its send time) is a measurement of the
leader's position and velocity at that time; the filter fuses them in send-time order,
whatever order they arrive in, and at each sampling instant predicts the leader to *now*.
It assumes the two clocks agree (as Alg. 2 does): send times and the robot's own time are
compared directly. It uses no predicted trajectory: only what the leader measured.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from synform.api import DelayParams, LeaderEstimate, LeaderSource, Received, Status


class ConstantVelocityKalman(LeaderSource):
    """State ``(x, y, vx, vy)``, white-noise acceleration; heading from the last turn rate."""

    mode = "kalman_cv"

    def __init__(
        self,
        delay: DelayParams,
        accel_noise_mps2: float = 0.5,
        pos_noise_m: float = 0.01,
        vel_noise_mps: float = 0.05,
        max_age_s: float = 2.0,
    ) -> None:
        super().__init__(delay)
        for name, value in (
            ("accel_noise_mps2", accel_noise_mps2),
            ("pos_noise_m", pos_noise_m),
            ("vel_noise_mps", vel_noise_mps),
            ("max_age_s", max_age_s),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, not {value!r}")
        self.q = accel_noise_mps2**2
        self.r = np.diag([pos_noise_m**2] * 2 + [vel_noise_mps**2] * 2)
        self.max_age_s = max_age_s
        self.reset()

    def reset(self) -> None:
        """Forget the leader (a new sender epoch)."""
        self.x: np.ndarray | None = None  # (x, y, vx, vy) at time self.t
        self.p = np.eye(4)
        self.t = -math.inf  # send time of the newest fused message
        self.theta, self.omega, self.seq = 0.0, 0.0, None

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        fused = False
        for rec in sorted(inbox, key=lambda r: r.msg.stime_s):
            m = rec.msg
            if m.stime_s <= self.t:  # older than what the filter holds: no use any more
                self.counters["late"] += 1
                continue
            x, y, th, v, w = m.traj[0].tolist()
            self._update(np.array([x, y, v * math.cos(th), v * math.sin(th)]), m.stime_s)
            self.theta, self.omega, self.seq, fused = th, w, m.seq, True
        if self.x is None:
            return LeaderEstimate(None, Status.WAITING)
        age = local_time_s - self.t
        if age > self.max_age_s:
            return LeaderEstimate(None, Status.STALE, self.seq)
        px, py, vx, vy = self._predicted(self.x, max(age, 0.0))
        state = np.array([px, py, self.theta + self.omega * age, math.hypot(vx, vy), self.omega])
        status = Status.FRESH if fused else Status.PREDICTED
        return LeaderEstimate(state, status, self.seq, age / self.params.period_s)

    @staticmethod
    def _transition(dt: float) -> np.ndarray:
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        return f

    def _predicted(self, x: np.ndarray, dt: float) -> np.ndarray:
        return self._transition(dt) @ x

    def _update(self, z: np.ndarray, t: float) -> None:
        """Predict to send time ``t``, then fuse the measurement ``z`` (all four states)."""
        if self.x is None:
            self.x, self.p, self.t = z, self.r.copy(), t
            return
        dt = t - self.t
        f = self._transition(dt)
        g = np.array([[dt * dt / 2, 0], [0, dt * dt / 2], [dt, 0], [0, dt]])
        x = f @ self.x
        p = f @ self.p @ f.T + self.q * (g @ g.T)
        k = p @ np.linalg.inv(p + self.r)  # the measurement is the state itself: H = I
        self.x, self.p, self.t = x + k @ (z - x), (np.eye(4) - k) @ p, t
