"""The I/O-linearization baseline of eq. 31-32 (paper §4.1, follower F2).

It maps the current formation error straight to velocities, with no input or state
constraints: a large error gives a large command at once -- the "velocity jump"
the receding-horizon controller avoids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synform.agents.plugin_contract import ControllerSetup, ControlOutput, ControlView


@dataclass(frozen=True)
class IoLinearizationParams:
    k1: float = 1.0  # gain K1 of eq. 31
    k2: float = 1.0  # gain K2 of eq. 31


def io_linearization_command(
    follower: tuple[float, float, float],
    leader: tuple[float, float, float],
    leader_velocity: tuple[float, float],
    rho_d: float,
    phi_d: float,
    params: IoLinearizationParams,
) -> tuple[float, float]:
    """Eq. 31 with the auxiliary points of eq. 32; returns ``(v_i, ω_i)``."""
    x_i, y_i, th_i = follower
    x_j, y_j, th_j = leader
    v_j, w_j = leader_velocity
    s_phi, c_phi = math.sin(phi_d), math.cos(phi_d)
    s_i, c_i = math.sin(th_i), math.cos(th_i)
    # eq. 32, corrected: as printed it mixes up sin/cos and θ_i/θ_j and does not converge.
    # (x_o, y_o) is the follower's handling point at L = ρ_d·cos φ_d ahead of it, and
    # (x_r, y_r) is where that point sits when the follower holds its eq. 5 slot.
    x_r = x_j + rho_d * s_phi * math.sin(th_j)
    y_r = y_j - rho_d * s_phi * math.cos(th_j)
    x_o = x_i + rho_d * c_phi * c_i
    y_o = y_i + rho_d * c_phi * s_i
    # eq. 31
    s_ij = math.sin(th_i - th_j)
    v_i = params.k1 * (x_r - x_o) * c_i + params.k2 * (y_r - y_o) * s_i + v_j + w_j * rho_d * s_phi
    w_i = (
        -params.k1 * (x_r - x_o) * s_i
        + params.k2 * (y_r - y_o) * c_i
        - v_j * s_ij
        - rho_d * s_phi * w_j * s_ij
    ) / (rho_d * c_phi)
    return v_i, w_i


class IoLinearization:
    """Eq. 31 as a controller (``agents.plugin_contract``): it predicts nothing, so its
    followers get the default prediction, its command held over the horizon."""

    def __init__(self, setup: ControllerSetup, k1: float = 1.0, k2: float = 1.0) -> None:
        if setup.leader_id is None:
            raise ValueError("io_linearization (eq. 31) is for followers; the root needs mpc")
        self.params = IoLinearizationParams(k1=k1, k2=k2)

    def control(self, view: ControlView) -> ControlOutput:
        lead = view.leader
        v, w = io_linearization_command(
            view.pose, lead[:3], lead[3:], view.rho_m, view.phi_rad, self.params
        )
        return ControlOutput((v, w))
