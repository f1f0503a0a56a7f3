"""What a run records, in one shape for both shells: per-tick rows and world samples.

The run folder's CSV columns are these field names (``docs/run_folder.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from synform.messages import Telemetry


@dataclass(slots=True)
class TickRecord:
    """One sampling instant of one robot, as its agent saw it (plus ground truth)."""

    robot: str
    step: int
    t_true_s: float  # true time (world / virtual clock)
    t_local_s: float  # the robot's own skewed clock
    x: float  # true pose at the tick
    y: float
    theta: float
    v_cmd: float  # command applied from this tick on
    w_cmd: float
    e_x: float | None  # eq. 10 as the robot computed it
    e_y: float | None
    e_theta: float | None
    action: str  # control | brake | hold
    status: str  # leader estimate status ("" for the root)
    seq_used: int | None
    ahead_steps: float | None
    idx: int | None
    syn_point: bool
    phase_error_s: float | None  # true time now - true time the used prediction was for
    solve_ms: float | None
    jitter_ms: float | None = None  # a process agent's wake-up lateness (host monotonic clock)
    x_meas: float | None = None  # the pose the robot received (pose noise); None: the true one
    y_meas: float | None = None
    theta_meas: float | None = None


TICK_FIELDS = tuple(f.name for f in fields(TickRecord))
MEASURED_FIELDS = ("x_meas", "y_meas", "theta_meas")  # absent from run folders before them


def tick_record(
    robot: str,
    step: int,
    t_true_s: float,
    pose: tuple[float, float, float] | None,
    command: tuple[float, float],
    tel: Telemetry | None,
    phase_error_s: float | None = None,
    measured: tuple[float, float, float] | None = None,
) -> TickRecord:
    """The one mapping of an agent's report (``tel``, None if it never came) plus what
    the shell knows (true time, true pose, the command applied, the measured pose where
    the world has pose noise) to a tick row."""
    xm, ym, thm = measured if measured is not None else (None, None, None)
    e = (tel.error if tel is not None else None) or (None, None, None)
    x, y, th = pose if pose is not None else (math.nan,) * 3
    return TickRecord(
        robot=robot,
        step=step,
        t_true_s=t_true_s,
        t_local_s=tel.t_local_s if tel is not None else math.nan,
        x=x,
        y=y,
        theta=th,
        v_cmd=command[0],
        w_cmd=command[1],
        e_x=e[0],
        e_y=e[1],
        e_theta=e[2],
        action=tel.action if tel is not None else "",
        status=tel.status if tel is not None else "",
        seq_used=tel.seq_used if tel is not None else None,
        ahead_steps=tel.ahead_steps if tel is not None else None,
        idx=tel.idx if tel is not None else None,
        syn_point=bool(tel is not None and tel.syn_point),
        phase_error_s=phase_error_s,
        solve_ms=tel.solve_ms if tel is not None else None,
        jitter_ms=tel.jitter_ms if tel is not None else None,
        x_meas=xm,
        y_meas=ym,
        theta_meas=thm,
    )


@dataclass
class WorldSamples:
    """Ground truth on a regular true-time grid."""

    t_s: list[float] = field(default_factory=list)
    poses: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    formation_error_m: dict[str, list[float]] = field(default_factory=dict)  # followers only


PLAN_FIELDS = ("t_true_s", "t_local_s", "seq", "k", "x", "y", "theta", "v", "w")


@dataclass(frozen=True, slots=True)
class PublishedPlan:
    """One instant's published trajectory (``StateMsg.traj``: row ``k`` is the predicted
    ``(x, y, θ, v, ω)`` ``k`` periods on) with the instant's true time, local time and seq:
    the rows of ``plans/<robot>.csv``, in :data:`PLAN_FIELDS` order."""

    t_true_s: float
    t_local_s: float  # the message's stime_s
    seq: int
    traj: np.ndarray  # (n, 5): the message's own array (a message is never changed)

    def rows(self) -> list[tuple[float | int, ...]]:
        head = (self.t_true_s, self.t_local_s, self.seq)
        return [(*head, k, *r) for k, r in enumerate(self.traj.tolist())]
