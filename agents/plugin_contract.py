"""The seam between Alg. 1's loop and the parts it plugs in: controllers and leader estimators.

``UnifiedAgent`` (Alg. 1) calls a controller only through :class:`Controller` and a leader
estimator only through :class:`LeaderEstimator`; the built-in MPC (Fig. 5), the
I/O-linearization baseline (eq. 31) and the five delay modes are written against them like a
user's plugin (docs/plugins.md). ``synform.api`` re-exports these types; a change that breaks
a plugin written against them is a major bump of ``synform.api.API_VERSION``.

Units are SI, angles in radians, poses ``(x, y, θ)`` in the world frame, velocities
``(v, ω)`` (forward speed, turn rate), leader rows ``(x, y, θ, v, ω)`` one period apart.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from synform.agents.delay.prediction import preview
from synform.agents.delay.source import DelayParams, LeaderEstimate
from synform.messages import Received, Sensed


@dataclass(frozen=True, slots=True)
class Bounds:
    """The robot's velocity and acceleration bounds (the scenario's ``controller`` table)."""

    v_max_mps: float
    w_max_radps: float
    a_v_max_mps2: float
    a_w_max_radps2: float


@dataclass(frozen=True)
class ControllerSetup:
    """What a controller knows about its robot's role, once, at construction."""

    robot_id: str
    leader_id: str | None  # None: the root, which tracks its virtual leader (Alg. 1)
    rho_m: float  # ρ_d of eq. 5 (0 for the root)
    phi_rad: float  # φ_d of eq. 5 (0 for the root)
    period_s: float  # δ: one command is held for one period
    horizon: int  # N: the rows of a plan
    d_m: float  # handling-point distance d of eq. 10
    bounds: Bounds
    radius_m: float  # own footprint disc
    reference: str  # "paper" (eq. 5's pose) or "slot" (the slot's own path), docs/control.md
    timer: Callable[[], float] | None = None  # the shell's clock, to measure compute only


@dataclass(frozen=True)
class ControlView:
    """One sampling instant as the controller sees it (all measured or estimated now)."""

    step: int  # sampling instant k of this robot
    local_time_s: float  # the robot's own wall clock at the instant
    pose: tuple[float, float, float]  # measured (x, y, θ)
    velocity: tuple[float, float]  # (v, ω) currently applied (the previous command)
    leader: tuple[float, float, float, float, float]  # the leader's (x, y, θ, v, ω) now
    rho_m: float
    phi_rad: float
    d_m: float
    error: tuple[float, float, float]  # eq. 10, against the slot the scenario's reference sets
    sensed: tuple[Sensed, ...]  # what the range sensor sees (discs in world coordinates)
    bounds: Bounds
    period_s: float
    horizon: int
    estimate: LeaderEstimate | None  # where ``leader`` came from (None: the root)
    _traj: np.ndarray  # the rows the estimate was read from
    _ahead_steps: float  # periods after their first row that ``leader`` lies
    _delay: DelayParams  # the estimator's reach (how far the rows may be extrapolated)
    _rows: np.ndarray | None = None  # ``leader_rows`` if the core computed them already

    @cached_property
    def leader_rows(self) -> np.ndarray:
        """(N + 1, 5): the leader now and over the next N periods, from its predicted
        trajectory (held or glided past its reach, as the delay modes do)."""
        if self._rows is not None:
            return self._rows
        return leader_preview(
            self._traj, self._ahead_steps, self.period_s, self.horizon, self._delay
        )


def make_view(**fields: object) -> ControlView:
    """A :class:`ControlView` of every field, built without the frozen ``__init__``'s
    per-field ``object.__setattr__`` (the core builds one per robot and instant; this is
    a tenth of the cost). The result is the same frozen object."""
    view = object.__new__(ControlView)
    view.__dict__.update(fields)
    if fields.get("_rows") is not None:  # already computed: the cached property's value
        view.__dict__["leader_rows"] = fields["_rows"]
    return view


def leader_preview(
    traj: np.ndarray, ahead_steps: float, period_s: float, horizon: int, d: DelayParams
) -> np.ndarray:
    """The leader's rows over the horizon from ``ahead_steps`` on, within ``d``'s reach."""
    return preview(traj, ahead_steps, period_s, horizon, d.max_ahead_steps, d.stop_steps)


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """What a controller decided: the command for this period, and optionally its plan."""

    command: tuple[float, float]  # (v, ω) applied until the next instant
    # (N, 2): the commands of this period and the N − 1 after it (row 0 is ``command``);
    # None: the core assumes ``command`` held over the horizon (the default prediction).
    plan: np.ndarray | None = None
    solve_ms: float | None = None  # compute time, for telemetry only


@runtime_checkable
class Controller(Protocol):
    """Maps one instant's view to a command. Built as ``factory(setup, **controller_params)``;
    may also have ``counters`` (a mapping of cumulative ints, reported per robot)."""

    def control(self, view: ControlView) -> ControlOutput: ...


@runtime_checkable
class LeaderEstimator(Protocol):
    """The leader's state at an instant of this robot's clock, from what arrived (the role
    of the delay modes). Built as ``factory(delay, **delay_params)`` with
    :class:`~agents.delay.source.DelayParams`; subclassing
    :class:`~agents.delay.source.LeaderSource` gives epochs and counters for free."""

    counters: Mapping[str, int]

    @property
    def epoch(self) -> int | None: ...

    def tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        """``inbox``: what arrived since the previous instant, with local receive times.
        A ``state`` of None says "no usable estimate" (the robot brakes, or holds with
        ``Status.HOLD``)."""
        ...

    def reset(self) -> None: ...


CONTROLLER_MEMBERS = ("control",)
ESTIMATOR_METHODS = ("tick", "reset")  # a class must have these; an instance also:
ESTIMATOR_MEMBERS = (*ESTIMATOR_METHODS, "counters", "epoch")


def missing_members(obj: object, members: Sequence[str]) -> list[str]:
    """The ``members`` (one of the tuples above) that ``obj`` lacks: empty if it has all."""
    return [n for n in members if not hasattr(obj, n)]
