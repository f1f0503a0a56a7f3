"""``synform ros2 bridge``: the fleet republished as ROS 2 topics in rmw_zenoh's format, on
the fleet's own router, so a ROS 2 graph there (``RMW_IMPLEMENTATION=rmw_zenoh_cpp``) can
list and echo them (docs/ros2.md, "Live bridge").

What it hears and what it publishes, per robot ``r``:

- ``world/pose/r`` (the world's publication every δ) → ``/r/odom`` and ``/tf``;
- ``world/cmd/r`` → ``/r/cmd_vel``; ``tx/r`` (the predicted trajectory) → ``/r/plan``;
- ``telemetry/r`` → ``/r/formation_error`` (eq. 10 as the robot computed it) and
  ``/r/local_clock`` (its own clock);
- the newest pose's true time → ``/clock``, so ROS 2 nodes with ``use_sim_time`` run on
  the run's true time.

Stamps are the run's true time: a pose carries it; anything else is stamped with the true
time of the newest pose plus the time since it arrived here. Zenoh callbacks only enqueue;
one thread decodes and publishes. Bad payloads are counted drops.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter

from synform import wire
from synform.messages import CommandMsg, PoseMsg, StateMsg, Telemetry
from synform.ros2 import ros_types as rt
from synform.ros2.ros_node import RosNode, RosPublisher
from synform.runtime.drop_log import DropLog
from synform.runtime.transport import Bus, Callback
from synform.scenario.schema import Scenario

log = logging.getLogger("synform.ros2.bridge")

NODE_NAME = "synform_bridge"
QUEUE_MAX = 20_000  # samples waiting to be republished; beyond: counted drops
POLL_S = 0.1  # how often the loop looks at ``stop`` while nothing arrives


class TrueTime:
    """The run's true time at an arrival here: the newest pose's ``t`` plus the monotonic
    time since it arrived (None before the first pose)."""

    def __init__(self) -> None:
        self._at: tuple[float, float] | None = None  # (pose t_s, its arrival)

    def pose(self, t_s: float, arrival_s: float) -> None:
        self._at = (t_s, arrival_s)

    def now(self, arrival_s: float) -> float | None:
        return None if self._at is None else self._at[0] + (arrival_s - self._at[1])


def _ns(t_s: float) -> int:
    return round(t_s * 1e9)


class Bridge:
    """The ROS 2 node ``/synform_bridge`` of one fleet: its publishers and what feeds them."""

    def __init__(self, bus: Bus, scn: Scenario, domain: int) -> None:
        self.scn = scn
        self.drops = DropLog(log)
        self.node = RosNode(bus, domain, NODE_NAME, self.drops)
        self.seen: Counter[str] = Counter()
        self._clock = TrueTime()
        self._q: queue.Queue[tuple[str, str, bytes, float]] = queue.Queue(QUEUE_MAX)
        self._pubs: dict[str, RosPublisher] = {}
        for r in scn.robots:
            for suffix, msgtype in (
                ("odom", rt.ODOMETRY),
                ("cmd_vel", rt.TWIST),
                ("plan", rt.PATH),
                ("formation_error", rt.VECTOR3_STAMPED),
                ("local_clock", rt.TIME_REFERENCE),
            ):
                topic = f"/{r}/{suffix}"
                self._pubs[topic] = self.node.publisher(topic, msgtype)
        self._pubs["/tf"] = self.node.publisher("/tf", rt.TF_MESSAGE)
        self._pubs["/clock"] = self.node.publisher("/clock", rt.CLOCK)
        self._clock_ns = -1  # the newest true time published on /clock
        fleet = scn.fleet
        for kind, key in (
            ("pose", wire.key_pose(fleet, "*")),
            ("cmd", wire.key_cmd(fleet, "*")),
            ("tx", wire.key_tx(fleet, "*")),
            ("telemetry", wire.key_telemetry(fleet, "*")),
        ):
            bus.subscribe(key, self._enqueuer(kind))

    def _enqueuer(self, kind: str) -> Callback:
        def callback(key: str, payload: bytes) -> None:
            try:
                self._q.put_nowait((kind, key, payload, time.monotonic()))
            except queue.Full:
                self.drops.drop("bridge_queue_full", key)

        return callback

    def run(self, stop: threading.Event) -> None:
        """Republish until ``stop`` is set."""
        while not stop.is_set():
            try:
                item = self._q.get(timeout=POLL_S)
            except queue.Empty:
                continue
            self.handle(*item)

    def handle(self, kind: str, key: str, payload: bytes, arrival_s: float) -> None:
        decode, owner = _DECODERS[kind]
        msg = self.drops.decoded(
            key, payload, decode, owner, f"{kind}_malformed", f"{kind}_wrong_robot"
        )
        if msg is None:
            return
        robot = owner(msg)
        if robot not in self.scn.robots:
            self.drops.drop(f"{kind}_unknown_robot", key)
            return
        if isinstance(msg, PoseMsg):
            self._clock.pose(msg.t_s, arrival_s)
            self._pose(msg)
        else:
            t_s = self._clock.now(arrival_s)
            if t_s is None:
                self.drops.drop(f"{kind}_before_start", key)
                return
            if isinstance(msg, CommandMsg):
                self._pubs[f"/{robot}/cmd_vel"].publish(rt.twist(msg.v_mps, msg.w_radps))
            elif isinstance(msg, StateMsg):
                self._plan(msg, _ns(t_s))
            else:
                self._telemetry(msg, _ns(t_s))
        self.seen[kind] += 1

    def _pose(self, pose: PoseMsg) -> None:
        t = _ns(pose.t_s)
        v, w = pose.velocity if pose.velocity is not None else (0.0, 0.0)
        xyt = (pose.x_m, pose.y_m, pose.theta_rad)
        self._pubs[f"/{pose.robot}/odom"].publish(rt.odometry(t, pose.robot, *xyt, v, w))
        self._pubs["/tf"].publish(rt.tf_message(t, {pose.robot: xyt}))
        if t > self._clock_ns:  # once per publication round of the world, not per robot
            self._clock_ns = t
            self._pubs["/clock"].publish(rt.clock(t))

    def _plan(self, state: StateMsg, t: int) -> None:
        step = _ns(state.period_s)
        rows = [(t + k * step, *map(float, row[:3])) for k, row in enumerate(state.traj)]
        self._pubs[f"/{state.sender}/plan"].publish(rt.path(t, rows))

    def _telemetry(self, tel: Telemetry, t: int) -> None:
        if tel.error is not None:
            frame = rt.base_link(tel.robot)
            msg = rt.vector3_stamped(t, frame, *tel.error)
            self._pubs[f"/{tel.robot}/formation_error"].publish(msg)
        clock = rt.time_reference(t, _ns(tel.t_local_s), tel.robot)
        self._pubs[f"/{tel.robot}/local_clock"].publish(clock)

    def summary(self) -> str:
        sent = {t: p.sent for t, p in self._pubs.items() if p.sent}
        drops = dict(self.drops.counts)
        return f"heard {dict(self.seen)}, published {sum(sent.values())} messages, drops {drops}"


_DECODERS = {
    "pose": (wire.decode_pose, lambda m: m.robot),
    "cmd": (wire.decode_cmd, lambda m: m.robot),
    "tx": (wire.decode_state, lambda m: m.sender),
    "telemetry": (wire.decode_telemetry, lambda m: m.robot),
}
