"""``synform ros2 world``: the world's role for robots that are ROS 2 robots. Each robot's
pose comes from its own ROS 2 topic (``/<robot>/odom``, ``nav_msgs/Odometry``, or with
``mocap`` a motion-capture ``/<robot>/pose``, ``geometry_msgs/PoseStamped``) over rmw_zenoh;
each agent's command goes to the robot as ``/<robot>/cmd_vel`` (``geometry_msgs/Twist``).

Towards the agents it does what the world does (docs/protocol.md, "Run lifecycle"): it
declares ``alive/world``, holds pose queries until T = 0, which is when every agent is
alive and every robot has sent a pose; then it answers the held queries, publishes every
robot's pose at T = 0 (never dropped) and every δ after, and answers pose queries with the
newest pose received. It delivers no pose ahead (``pose_next``): the robot's future is the
robot's, so agents ask each instant. What it does not do: the range sensor (``sensed`` is
empty: no obstacle or neighbour avoidance from it), ground truth, metrics or a run folder,
the watchdog's braking of a lost agent's robot (a ROS 2 robot's own cmd_vel timeout does
that), checkpoints (docs/ros2.md, "The world's role")."""

from __future__ import annotations

import heapq
import logging
import math
import threading
import time
from typing import Any

from synform import wire
from synform.messages import PoseMsg
from synform.ros2 import ros_types as rt
from synform.ros2.ros_node import RosNode, RosPublisher
from synform.runtime.drop_log import DropLog
from synform.runtime.realtime import sleep_until
from synform.runtime.transport import Bus, HeldQuery
from synform.scenario.schema import Scenario

log = logging.getLogger("synform.ros2.world")

NODE_NAME = "synform_world"
AHEAD_SLACK_S = 0.002  # the period's tick is this close: sleep_until's precise wait takes it


class RosWorld:
    """The world of one run whose robots are ROS 2 robots (node ``/synform_world``)."""

    def __init__(self, bus: Bus, scn: Scenario, domain: int, mocap: bool = False) -> None:
        self.bus = bus
        self.scn = scn
        self._mocap = mocap
        self.drops = DropLog(log)
        self.node = RosNode(bus, domain, NODE_NAME, self.drops)
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)  # a pose delivered ahead fell due sooner
        self._due: list[tuple[float, str, int]] = []  # (monotonic time, robot, step) ahead
        self._t0: float | None = None  # monotonic time of T = 0
        self._poses: dict[str, tuple[float, float, float]] = {}
        self._velocity: dict[str, tuple[float, float]] = {}  # odometry's (mocap: the command)
        self._alive: set[str] = set()
        self._held: dict[str, HeldQuery] = {}
        self._ready = threading.Event()
        self.forwarded = 0
        fleet = scn.fleet
        self._cmd_pubs: dict[str, RosPublisher] = {}
        for r in scn.robots:
            self._cmd_pubs[r] = self.node.publisher(f"/{r}/cmd_vel", rt.TWIST)
            if mocap:
                self.node.subscribe(f"/{r}/pose", rt.POSE_STAMPED, self._on_mocap(r))
            else:
                self.node.subscribe(f"/{r}/odom", rt.ODOMETRY, self._on_odom(r))
        self._pose_pubs = {
            r: bus.publisher(wire.key_pose(fleet, r), express=False, droppable=True)
            for r in scn.robots
        }
        self._next_pubs = {
            r: bus.publisher(wire.key_pose_next(fleet, r), droppable=True) for r in scn.robots
        }
        bus.holding_queryable(wire.key_pose(fleet, "*"), self._on_pose_query)
        bus.subscribe(wire.key_cmd(fleet, "*"), self._on_cmd)
        bus.watch_alive(wire.key_alive(fleet, "agent/*"), self._on_alive)
        bus.token(wire.key_alive(fleet, "world"))

    # -- callbacks (Zenoh threads: short) --------------------------------------------------

    def _store(self, robot: str, pose: Any, velocity: tuple[float, float] | None) -> None:
        xyt = (pose.position.x, pose.position.y, rt.theta_of(pose.orientation))
        if not all(math.isfinite(v) for v in (*xyt, *(velocity or ()))):
            self.drops.drop("ros_pose_not_finite", robot)
            return
        with self._lock:
            self._poses[robot] = xyt
            if velocity is not None:
                self._velocity[robot] = velocity
            self._check_ready()

    def _on_odom(self, robot: str) -> Any:
        def on(msg: Any) -> None:
            tw = msg.twist.twist
            self._store(robot, msg.pose.pose, (tw.linear.x, tw.angular.z))

        return on

    def _on_mocap(self, robot: str) -> Any:
        return lambda msg: self._store(robot, msg.pose, None)

    def _on_alive(self, key: str, alive: bool) -> None:
        rid = wire.key_last(key)
        if rid in self.scn.robots:
            with self._lock:
                (self._alive.add if alive else self._alive.discard)(rid)
                self._check_ready()

    def _check_ready(self) -> None:
        if len(self._alive) == len(self._poses) == len(self.scn.robots):
            self._ready.set()

    def _reply(self, rid: str, t: float) -> tuple[str, bytes]:
        """The newest pose of ``rid`` at true time ``t`` (under the lock)."""
        pose = PoseMsg(rid, *self._poses[rid], t, (), velocity=self._velocity.get(rid, (0.0, 0.0)))
        return wire.key_pose(self.scn.fleet, rid), wire.encode_pose(pose)

    def _on_pose_query(
        self, key: str, parameters: str, held: HeldQuery
    ) -> list[tuple[str, bytes]] | None:
        rid = wire.key_last(key)
        if rid not in self.scn.robots:
            self.drops.drop("pose_unknown_robot", key)
            return []
        with self._lock:
            if self._t0 is not None:
                return [self._reply(rid, time.monotonic() - self._t0)]
            replaced = self._held.pop(rid, None)
            self._held[rid] = held
        if replaced is not None:
            replaced.answer([])
        return None

    def _on_cmd(self, key: str, payload: bytes) -> None:
        cmd = self.drops.decoded(
            key, payload, wire.decode_cmd, lambda c: c.robot, "cmd_malformed", "cmd_wrong_robot"
        )
        if cmd is None:
            return
        if cmd.robot not in self.scn.robots:
            self.drops.drop("cmd_unknown_robot", key)
            return
        with self._lock:
            if self._t0 is None:
                self.drops.drop("cmd_before_start", key)
                return
            if self._mocap:  # no odometry: the velocity is the command the robot got
                self._velocity[cmd.robot] = (cmd.v_mps, cmd.w_radps)
            if cmd.next_in_s is not None:
                heapq.heappush(
                    self._due, (time.monotonic() + cmd.next_in_s, cmd.robot, cmd.step + 1)
                )
                self._wake.notify()
        self._cmd_pubs[cmd.robot].publish(rt.twist(cmd.v_mps, cmd.w_radps))
        self.forwarded += 1

    # -- the run ---------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> bool:
        """Wait for every agent and every robot's first pose, then serve poses until
        ``stop`` or ``duration_s`` of true time; whether the run started."""
        log.info("waiting for agents and ROS 2 poses of %s", ", ".join(self.scn.robots))
        while not self._ready.wait(0.1):
            if stop.is_set():
                return False
        period = self.scn.period_s
        with self._lock:
            self._t0 = time.monotonic()
            start = {r: self._reply(r, 0.0) for r in self.scn.robots}
            held = [(q, start[r]) for r, q in self._held.items()]
            self._held.clear()
        log.info("run started: %s, %g s", self.scn.name, self.scn.duration_s)
        for query, reply in held:
            query.answer([reply])
        for key, payload in start.values():  # it starts the waiting agents: never dropped
            self.bus.put(key, payload)
        k = 1
        while not stop.is_set() and k * period <= self.scn.duration_s:
            tick = self._t0 + k * period
            ahead = self._wait_ahead(tick)
            for key_robot, payload in ahead:
                self._next_pubs[key_robot].put(payload)
            if ahead:
                continue
            sleep_until(tick)
            k += 1
            with self._lock:
                t = time.monotonic() - self._t0
                poses = dict(self._poses)
            for r, pose in poses.items():
                self._pose_pubs[r].put(wire.encode_pose(PoseMsg(r, *pose, t)))
        return True

    def _wait_ahead(self, tick: float) -> list[tuple[str, bytes]]:
        """Wait until ``tick`` is near (AHEAD_SLACK_S) unless a pose delivered ahead falls due
        first; the poses due (robot, payload: the newest pose of its robot now), or none."""
        with self._wake:
            while True:
                now = time.monotonic()
                if self._due and self._due[0][0] <= now:
                    break
                wake = tick - AHEAD_SLACK_S
                if self._due:
                    wake = min(wake, self._due[0][0])
                if wake <= now:
                    return []
                self._wake.wait(wake - now)
            out = []
            while self._due and self._due[0][0] <= now:
                _, r, step = heapq.heappop(self._due)
                velocity = self._velocity.get(r, (0.0, 0.0))
                pose = PoseMsg(r, *self._poses[r], now - self._t0, (), step, velocity)
                out.append((r, wire.encode_pose(pose)))
            return out
