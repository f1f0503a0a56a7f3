"""The receding-horizon controller of Fig. 5 (``MpcController``) as a controller plugin.

With the paper's reference it solves Fig. 5's problem on eq. 10's error with the leader's
velocity; with the slot reference it tracks the slot's path over the horizon
(``slot_twists`` of the leader's rows, docs/control.md). Either way it keeps its distance from
what the range sensor sees (``agents.control.avoidance``) and its plan is the MPC's commands.
"""

from __future__ import annotations

from typing import Any

from synform.agents.control.avoidance import object_params
from synform.agents.control.mpc import MpcController, MpcParams
from synform.agents.plugin_contract import ControllerSetup, ControlOutput, ControlView
from synform.agents.tracking_error import slot_twists


class MpcPlugin:
    """Fig. 5's MPC behind :class:`~agents.plugin_contract.Controller`."""

    def __init__(
        self,
        setup: ControllerSetup,
        params: MpcParams,
        compiled: tuple[Any, str] | None = None,
        slot_blend_mps: float = 0.1,
    ) -> None:
        """``compiled``: the shell's compiled solver (``MpcController``)."""
        self.params = params
        self.radius_m = setup.radius_m
        self.slot_blend_mps = slot_blend_mps
        self.mpc = MpcController(params, setup.timer, compiled)

    @property
    def backend(self) -> str:
        return self.mpc.backend

    @property
    def counters(self) -> dict[str, int]:
        """The solver's own counters, where it keeps them (its outcomes per solve)."""
        return dict(getattr(self.mpc, "counters", {}))

    def reset(self) -> None:
        self.mpc.reset()

    def control(self, view: ControlView) -> ControlOutput:
        p = self.params
        objects = None  # most instants of most robots sense nothing: the solver holds it ready
        if view.sensed:
            objects = object_params(
                view.pose, view.sensed, self.radius_m, p.safety_margin_m, p.avoid_slots
            )
        if p.reference == "slot":
            twists = slot_twists(
                view.leader_rows, view.rho_m, view.phi_rad, p.period_s, self.slot_blend_mps
            )
            sol = self.mpc.track(view.error, view.velocity, twists, view.pose[2], objects)
        else:
            sol = self.mpc.solve(
                view.error,
                view.velocity,
                view.leader[3:],
                view.rho_m,
                view.phi_rad,
                view.pose[2],
                objects,
            )
        v, w = sol.commands[0].tolist()
        return ControlOutput((v, w), sol.commands, sol.solve_ms)
