"""One robot's per-instant decisions around its controller, pure, for both shells.

The controller (``UnifiedAgent``, Alg. 1) decides what to command from a pose and the
leader's messages. Around it a real robot has to decide what to do when things fail, and
those decisions live here so that the virtual-time shell and the process shell make the
same ones:

* **pose or no pose.** With a pose, the controller ticks. Without one (the world or the
  router is unreachable) the leader source still takes the instant's messages
  (``UnifiedAgent.tick_without_pose``), so Alg. 2/3's ``idx`` stays aligned with the
  sampling instants; for ``blind_ticks`` instants in a row the held command is sent
  again (zero-order hold: one lost reply is not an outage; the actuators already apply
  it, and sending it asks the world for the next instant's pose, so one late pose does
  not leave the next instant to a query), after that the **safe stop** (decelerate
  within the acceleration bounds) until poses return. Before its first pose a robot
  sends nothing: it has no command to hold;
* **a bounded inbox**: at most ``inbox_max`` messages between two instants, the rest
  dropped and counted (``inbox_full``), so a flood cannot grow memory;
* **live clock faults**: at most ``clock_faults_max`` pending; each becomes a clock event
  at the next instant's true time (a wall-clock step changes only ``local``, a drift only
  the oscillator's rate from then on);
* **epochs**: the controller's messages carry the epoch it was made with; a restarted
  robot is a new ``AgentLoop`` with a new epoch (the leader source retires old ones);
* **the actuators' real velocity**: at its first instant with a pose, and the first after
  a blind spell, the controller starts from the velocity the actuators measure, where the
  shell has it: a restarted agent's robot may still be moving, and a world that was down
  braked its robots while the commands went nowhere; from a velocity it only believed,
  the next command could change the real one by more than the acceleration bound;
* **the pose filter** (``agents.pose_filter``, optional): the controller sees the filtered
  pose, so its command, its published prediction and its tracking error use it.

Times, poses and messages are arguments; nothing here reads a clock or does I/O. The
inbox and the clock-fault queue may be filled from another thread than the one calling
:meth:`AgentLoop.instant` (deque appends and pops are atomic).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from synform.agents.alg1_unified_control import TickResult, UnifiedAgent
from synform.agents.clock import ClockEvent, SkewedClock
from synform.agents.delay import LeaderEstimate
from synform.agents.pose_filter import PoseFilter
from synform.messages import Received, Sensed, StateMsg, Telemetry

BLIND_TICKS = 3  # instants without a pose before braking (one lost reply is not an outage)
INBOX_MAX = 1024  # messages between two instants; far above one leader's rate
CLOCK_FAULTS_MAX = 16  # pending live clock faults (a flood cannot grow memory)


@dataclass(frozen=True, slots=True)
class Instant:
    """What one sampling instant decided."""

    step: int
    local_s: float  # the robot's wall clock at the instant
    command: tuple[float, float] | None  # to send to the actuators; None: send nothing
    message: StateMsg | None  # own predicted trajectory for the followers; None: none
    action: str  # control | brake | hold (the controller's), or no_pose
    estimate: LeaderEstimate | None
    result: TickResult | None  # None without a pose


class AgentLoop:
    """The decisions of one robot's sampling instants (module docstring)."""

    def __init__(
        self,
        core: UnifiedAgent,
        clock: SkewedClock,
        blind_ticks: int = BLIND_TICKS,
        inbox_max: int = INBOX_MAX,
        clock_faults_max: int = CLOCK_FAULTS_MAX,
        pose_filter: PoseFilter | None = None,
    ) -> None:
        self.core = core
        self.pose_filter = pose_filter
        self.clock = clock
        self.blind_ticks = blind_ticks
        self.inbox_max = inbox_max
        self.clock_faults_max = clock_faults_max
        self.blind = 0  # instants in a row without a pose
        self._started = False  # an instant with a pose has been
        self._inbox: deque[Received] = deque()
        self._clock_faults: deque[tuple[float, float | None]] = deque()

    @property
    def rid(self) -> str:
        return self.core.spec.robot_id

    @property
    def epoch(self) -> int:
        return self.core.epoch

    # -- what arrives between instants -------------------------------------------------------

    def offer(self, rec: Received) -> bool:
        """A decoded message for the next instant; False if the inbox is full (the shell
        counts the drop: ``inbox_full``)."""
        if len(self._inbox) >= self.inbox_max:
            return False
        self._inbox.append(rec)
        return True

    def offer_clock_fault(self, step_s: float, drift_ppm: float | None) -> bool:
        """A live clock fault for the next instant; False if too many are pending (the
        shell counts the drop: ``clock_fault_full``)."""
        if len(self._clock_faults) >= self.clock_faults_max:
            return False
        self._clock_faults.append((step_s, drift_ppm))
        return True

    def apply_clock_faults(self, true_s: float) -> list[ClockEvent]:
        """Pending clock faults become clock events at ``true_s``; returns them."""
        applied = []
        while self._clock_faults:
            step_s, drift_ppm = self._clock_faults.popleft()
            ev = ClockEvent(true_s, step_s, drift_ppm)
            c = self.clock
            self.clock = SkewedClock(c.offset_s, c.drift_ppm, (*c.events, ev))
            applied.append(ev)
        return applied

    @property
    def clock_faults_pending(self) -> bool:
        return bool(self._clock_faults)

    @property
    def queued(self) -> tuple[int, int]:
        """(messages in the inbox, pending clock faults): both bounded."""
        return len(self._inbox), len(self._clock_faults)

    @property
    def counters(self) -> dict[str, int]:
        """The loop's own counts for the telemetry: ``pose_outliers``, measured poses the
        filter rejected (once non-zero)."""
        n = self.pose_filter.rejected if self.pose_filter is not None else 0
        return {"pose_outliers": n} if n else {}

    # -- one instant -------------------------------------------------------------------------

    def instant(
        self,
        step: int,
        local_s: float,
        pose: tuple[float, float, float] | None,
        sensed: Sequence[Sensed] = (),
        velocity: tuple[float, float] | None = None,
    ) -> Instant:
        """Sampling instant ``step`` at wall-clock reading ``local_s``, with the measured
        pose (None: none came in time), what the range sensor sees and, where the shell
        has it, the velocity the actuators measure (odometry)."""
        inbox = [self._inbox.popleft() for _ in range(len(self._inbox))]
        core = self.core
        if pose is None:
            self.blind += 1
            brake = self.blind > self.blind_ticks  # no world for a while: stop safely, blind
            est = core.tick_without_pose(step, local_s, inbox, brake)
            # Braking: the safe stop's next command; holding: the held one, once there is one.
            command = core.velocity if brake or self._started else None
            return Instant(step, local_s, command, None, "no_pose", est, None)
        if velocity is not None and (self.blind or not self._started):
            # Its own commands may not have reached the actuators (a restart, or an outage
            # the world braked through): control on from what they really do.
            core.velocity = velocity
        self._started = True
        self.blind = 0
        if self.pose_filter is not None:  # with the command applied since the last instant
            pose = self.pose_filter.update(step, pose, core.velocity)
        res = core.tick(step, local_s, pose, inbox, sensed)
        return Instant(step, local_s, res.command, res.message, res.action, res.estimate, res)

    def last_command(self, step: int, local_s: float) -> tuple[float, float] | None:
        """Stopping: the first period of the safe stop, to send as the last command while
        the world still answers (None once braking blind: the world is gone, or the run is
        over); once the agent is gone, the robot's watchdog in the world brakes the rest."""
        if self.blind > self.blind_ticks:
            return None
        self.core.tick_without_pose(step, local_s, (), brake=True)
        return self.core.velocity

    def telemetry(
        self,
        it: Instant,
        counters: dict[str, int],
        pid: int = 0,
        jitter_ms: float = 0.0,
        pose_rtt_ms: float | None = None,
        tick_ms: float = 0.0,
        deadline_misses: int = 0,
        skipped_ticks: int = 0,
        cpu_s: float = 0.0,
        rss_mb: float = 0.0,
    ) -> Telemetry:
        """The report of instant ``it``; the keyword fields are the shell's own
        measurements (the virtual-time shell has none)."""
        res, est = it.result, it.estimate
        applied = it.command if it.command is not None else (0.0, 0.0)
        return Telemetry(
            robot=self.rid,
            epoch=self.epoch,
            step=it.step,
            pid=pid,
            t_local_s=it.local_s,
            action=it.action,
            status=str(est.status) if est is not None else "",
            error=res.error if res is not None else None,
            command=applied,
            seq_used=est.seq if est is not None else None,
            ahead_steps=est.ahead_steps if est is not None else None,
            idx=est.idx if est is not None else None,
            syn_point=bool(est is not None and est.syn_point),
            solve_ms=_finite_or_none(res.solve_ms if res is not None else None),
            jitter_ms=jitter_ms,
            pose_rtt_ms=pose_rtt_ms,
            tick_ms=tick_ms,
            deadline_misses=deadline_misses,
            skipped_ticks=skipped_ticks,
            counters=dict(counters),
            cpu_s=cpu_s,
            rss_mb=rss_mb,
        )


def _finite_or_none(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None
