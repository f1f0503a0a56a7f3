"""The pose filter (pure): an extended Kalman filter over the robot's own pose and velocity,
from the poses it receives and the commands it applied (docs/control.md, "The pose
filter").

State ``(x, y, θ, v, ω)``, the velocity the robot really moves with. Between two instants
``dt`` apart (steps × δ, from the robot's own sampling, which a wall-clock step cannot
disturb) the velocity goes towards the command it applied then with the motors' assumed
lag ``tau_s`` (``sim_world.motors.lag``; 0: it is the command at once, so the velocity
estimate is the command), and the pose moves by eq. 3 at the velocity's mean over ``dt``.
Process noise: position and heading rates off the model by ``q_xy`` (m/s) and ``q_θ``
(rad/s), velocities by ``q_v`` (m/s²) and ``q_ω`` (rad/s²), white. Measurement: the
pose, with deviations σ_xy and σ_θ. A measurement whose Mahalanobis distance exceeds the
gate (χ² with 3 degrees of freedom at 1 − 1e-4: 21.1) is an outlier: not used, counted
(``rejected``); the pose goes on by the prediction. An outlier is one measurement (a
marker swap): after ``max_rejected`` in a row the filter is what is wrong (the motion left
its model), and it starts over from the measurement. So does a gap longer than
``reset_s`` (a long blind spell, a restart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synform.sim_world.motors import lag

_H = np.hstack([np.eye(3), np.zeros((3, 2))])
_I5 = np.eye(5)


@dataclass(frozen=True)
class PoseFilterParams:
    sigma_xy_m: float = 0.01  # what the filter assumes of the measured position
    sigma_theta_rad: float = 0.01
    q_xy_mps: float = 0.003
    q_theta_radps: float = 0.0002
    q_v_mps2: float = 0.5
    q_w_radps2: float = 0.5
    tau_s: float = 0.0  # the motors' lag the filter assumes (0: ideal actuators)
    gate: float = 21.1  # χ²₃ at 1 − 1e-4
    reset_s: float = 1.0
    max_rejected: int = 2  # outliers in a row before the filter starts over


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PoseFilter:
    """One robot's EKF (module docstring)."""

    def __init__(self, params: PoseFilterParams, period_s: float) -> None:
        self.params = params
        self.period_s = period_s
        p = params
        self._r = np.diag([p.sigma_xy_m**2, p.sigma_xy_m**2, p.sigma_theta_rad**2])
        self._q_rate = np.diag(
            [p.q_xy_mps**2, p.q_xy_mps**2, p.q_theta_radps**2, p.q_v_mps2**2, p.q_w_radps2**2]
        )
        self.x: np.ndarray | None = None  # the state; None before the first measurement
        self.p = np.zeros((5, 5))
        self.step: int | None = None  # of the state
        self.rejected = 0  # outliers not used
        self._in_a_row = 0

    def _predict(self, step: int, command: tuple[float, float]) -> None:
        assert self.x is not None and self.step is not None
        dt = (step - self.step) * self.period_s
        if dt <= 0.0:
            return
        x, y, th, v0, w0 = self.x.tolist()
        tau = self.params.tau_s
        (v, v1), (w, w1) = lag(v0, command[0], tau, dt), lag(w0, command[1], tau, dt)
        beta = tau / dt * (1.0 - math.exp(-dt / tau)) if tau > 0.0 else 0.0  # d mean / d u0
        decay = math.exp(-dt / tau) if tau > 0.0 else 0.0  # d end / d u0
        a = th + 0.5 * w * dt
        c, s = math.cos(a), math.sin(a)
        self.x = np.array([x + v * dt * c, y + v * dt * s, th + w * dt, v1, w1])
        f = _I5.copy()
        f[0, 2], f[1, 2] = -v * dt * s, v * dt * c
        f[0, 3], f[1, 3] = beta * dt * c, beta * dt * s
        f[0, 4], f[1, 4] = -0.5 * v * dt * dt * s * beta, 0.5 * v * dt * dt * c * beta
        f[2, 4] = beta * dt
        f[3, 3] = f[4, 4] = decay
        self.p = f @ self.p @ f.T + self._q_rate * dt
        self.step = step

    def update(
        self, step: int, pose: tuple[float, float, float], command: tuple[float, float]
    ) -> tuple[float, float, float]:
        """The filtered pose at instant ``step``, given the measured ``pose`` there and the
        command applied since the previous instant."""
        gap = None if self.step is None else (step - self.step) * self.period_s
        lost = self._in_a_row >= self.params.max_rejected
        if self.x is None or gap is None or gap > self.params.reset_s or gap < 0.0 or lost:
            self._in_a_row = 0
            self.x = np.array([*pose, *command], dtype=float)
            self.p = np.diag([*np.diag(self._r), 0.0, 0.0])
            self.step = step
            return pose
        self._predict(step, command)
        assert self.x is not None
        nu = np.array(pose) - self.x[:3]
        nu[2] = _wrap(float(nu[2]))
        s = _H @ self.p @ _H.T + self._r
        s_inv = np.linalg.inv(s)
        if float(nu @ s_inv @ nu) > self.params.gate:
            self.rejected += 1
            self._in_a_row += 1
        else:
            self._in_a_row = 0
            k = self.p @ _H.T @ s_inv
            self.x = self.x + k @ nu
            self.p = (_I5 - k @ _H) @ self.p
        x, y, th = self.x[:3].tolist()
        return x, y, th

    @property
    def velocity(self) -> tuple[float, float] | None:
        """The estimated (v, ω); None before the first measurement."""
        return None if self.x is None else (float(self.x[3]), float(self.x[4]))
