"""Project-wide message types (pure data; the byte encoding lives in ``synform.wire``)."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

# Columns of a predicted trajectory row / of a robot state vector.
STATE_FIELDS = ("x", "y", "theta", "v", "w")
X, Y, THETA, V, W = range(5)


@dataclass(frozen=True, slots=True)
class StateMsg:
    """A robot's predicted trajectory, broadcast once per sampling instant (Alg. 2/3).

    ``traj[k]`` is the sender's predicted state ``(x, y, θ, v, ω)`` ``k`` of its sampling
    periods after ``stime_s``: ``traj[0]`` is its state now, ``traj[D]`` the state it
    expects ``D`` periods ahead (what Alg. 2 calls "the predicted state beyond D̄").
    """

    sender: str
    epoch: int  # changes when the sender restarts: seq numbers restart with it
    seq: int  # sender's sampling-step counter (eq. 25: +1 per message)
    stime_s: float  # sender's own (skewed) wall-clock time at sampling
    period_s: float  # sender's nominal sampling period δ
    traj: np.ndarray  # shape (n, 5), float64, finite


@dataclass(frozen=True, slots=True)
class Received:
    """A message as a receiver saw it: with its own oscillator's reading at arrival.

    ``recv_mono_s`` counts from the receiver's sampling instant 0, so instant ``k`` is at
    ``k·δ`` on the same base. The oscillator, not the wall clock: a wall-clock step must
    not move receive times (docs/sync.md)."""

    msg: StateMsg
    recv_mono_s: float


@dataclass(frozen=True, slots=True)
class CommandMsg:
    """A robot's velocity command for one sampling instant (agent -> world)."""

    robot: str
    epoch: int  # the agent's run identity (changes on restart)
    step: int  # the sampling instant it was computed at (= the seq of that tick's message)
    v_mps: float
    w_radps: float
    # True seconds from sending to the sender's next sampling instant: the world answers
    # with the robot's pose there (``PoseMsg.step`` = step + 1). None: no pose wanted.
    next_in_s: float | None = None


@dataclass(frozen=True, slots=True)
class Sensed:
    """One object a robot's range sensor sees: a disc in world coordinates, with its
    velocity (zero for an obstacle)."""

    x_m: float
    y_m: float
    radius_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0


@dataclass(frozen=True, slots=True)
class PoseMsg:
    """A robot's true pose as the world computed it (world -> agent, monitors), and in a
    query's reply (or a pose delivered ahead) what its range sensor sees and the velocity
    its actuators apply at the same instant."""

    robot: str
    x_m: float
    y_m: float
    theta_rad: float
    t_s: float  # the world's true time: for monitors, and an agent's start; never control
    sensed: tuple[Sensed, ...] = ()
    step: int | None = None  # a pose delivered ahead: the sampling instant it is for
    # (v, ω) in the robot's frame, as its actuators apply them (its odometry); None: not sent
    velocity: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Telemetry:
    """What an agent reports after each sampling instant (agent -> world, monitors)."""

    robot: str
    epoch: int
    step: int
    pid: int
    t_local_s: float  # the agent's own skewed clock at the instant (its stime)
    action: str  # control | brake | hold (the core's), or no_pose (no core tick)
    status: str  # leader estimate status ("" for the root or without a core tick)
    error: tuple[float, float, float] | None  # eq. 10 as the agent computed it
    command: tuple[float, float]  # (v, ω) sent to the world this instant
    seq_used: int | None
    ahead_steps: float | None
    idx: int | None
    syn_point: bool
    solve_ms: float | None
    jitter_ms: float  # wake-up time minus the intended sampling instant (host monotonic clock)
    pose_rtt_ms: float | None  # pose query round trip
    tick_ms: float  # wake-up to all messages published
    deadline_misses: int  # cumulative: ticks that overran their period
    skipped_ticks: int  # cumulative: sampling instants skipped after an overrun
    counters: dict[str, int]  # the core's counters plus the process's drops
    cpu_s: float  # process CPU time so far
    rss_mb: float  # peak resident set size


ID_PATTERN = r"[A-Za-z0-9_-]{1,32}"  # robot ids and fleet names
ROBOT_ID = re.compile(f"^{ID_PATTERN}$")
