"""`synform ros2 world` in the world's place, with stand-in ROS 2 robots: each is a
unicycle integrated here that speaks only rmw_zenoh's format (its keys written out from the
design document, CDR by rosbags): it publishes /<robot>/odom and obeys /<robot>/cmd_vel.
Through the real emulator and agents, the formation settles."""

from __future__ import annotations

import math
import struct
import threading
import time
from pathlib import Path

import zenoh
from rosbags.typesys import Stores, get_typestore
from runtime_procs import synform, wait_for_emulator, wait_until

from synform.ros2 import ros_types as rt
from synform.runtime.transport import Bus, free_endpoint
from synform.sim_world.formation import formation_error_m

LONG_RUN_S = 40  # about how long this module runs: the longest start first (conftest)

PAIR = """
name = "ros2_pair"
duration_s = 40.0
period_s = 0.1
seed = 3

[network]
delay = { dist = "constant", delay_s = 0.0 }

[robots.leader]
pose = { x_m = 0.0, y_m = 0.0, theta_deg = 0.0 }
reference = { v_mps = 0.5, w_radps = 0.0 }

[robots.f1]
pose = { x_m = -2.0, y_m = -1.5, theta_deg = 0.0 }
leader = "leader"
rho_m = 1.0
phi_deg = 30.0
delay_mode = "none"
"""
START = {"leader": (0.0, 0.0, 0.0), "f1": (-2.0, -1.5, 0.0)}
RHO_M, PHI_RAD = 1.0, math.radians(30.0)
# `synform sim` of this scenario settles (0.1 m) at 7.5 s with a steady RMS of 0.9 mm. Here
# the plant is integrated in real time and its pose is at most one odometry period (10 ms)
# plus a loopback trip old when an agent reads it; that changes the transient little, so
# 25 s of true time (over 3x the sim's) is a bound on behaviour, not a random draw. The one
# random duration, processes starting on a loaded machine, is waited for as a condition.
SETTLE_BY_S = 25.0
HOLD_S = 2.0  # settled: under the threshold for this long
THRESHOLD_M = 0.1
STEP_S = 0.01  # the stand-in robots' integration and odometry period
STARTUP_S = 120.0  # agents load the compiled solver; under load this can take long

STORE = get_typestore(Stores.ROS2_JAZZY)
TWIST = "geometry_msgs/msg/Twist"
ODOM = "nav_msgs/msg/Odometry"


def _key(robot: str, topic: str, msgtype: str) -> str:
    """``<domain>/<name>/<DDS type>/<type hash>``, as rmw_zenoh's design document says."""
    pkg, _, name = msgtype.split("/")
    return f"0/{robot}/{topic}/{pkg}::msg::dds_::{name}_/{STORE.hash_rihs01(msgtype)}"


class StandInRobots:
    """ROS 2 robots on their own Zenoh session: unicycles (eq. 3, exact arcs) under the
    newest cmd_vel, odometry every STEP_S; the formation error of f1 at each step."""

    def __init__(self, endpoint: str) -> None:
        cfg = zenoh.Config.from_json5(
            f'{{mode: "client", connect: {{endpoints: ["{endpoint}"]}},'
            " scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}"
        )
        self.session = zenoh.open(cfg)
        self.pose = dict(START)
        self.cmd = {r: (0.0, 0.0) for r in START}
        self.commands = 0
        self.errors: list[tuple[float, float]] = []  # (seconds since the first command, m)
        self.tokens: set[str] = set()
        self._lock = threading.Lock()
        self._first_cmd_s: float | None = None
        zid = str(self.session.info.zid())
        self._tokens = []
        for i, r in enumerate(START):
            self.session.declare_subscriber(_key(r, "cmd_vel", TWIST), self._on_cmd(r))
            node = f"@ros2_lv/0/{zid}/{i}/{i}/NN/%/%/{r}_base"
            self._tokens.append(self.session.liveliness().declare_token(node))
        self._odom = {r: self.session.declare_publisher(_key(r, "odom", ODOM)) for r in START}
        self.session.liveliness().declare_subscriber(
            "@ros2_lv/0/**", lambda s: self.tokens.add(str(s.key_expr)), history=True
        )
        self._seq = 0
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_cmd(self, robot: str):
        def on(sample: zenoh.Sample) -> None:
            msg = STORE.deserialize_cdr(sample.payload.to_bytes(), TWIST)
            with self._lock:
                self.cmd[robot] = (msg.linear.x, msg.angular.z)
                self.commands += 1
                if self._first_cmd_s is None:
                    self._first_cmd_s = time.monotonic()

        return on

    def _run(self) -> None:
        last = time.monotonic()
        while not self.stop.is_set():
            time.sleep(STEP_S)  # the plant's own pace (not a wait for a condition)
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                for r, (x, y, th) in self.pose.items():
                    v, w = self.cmd[r]
                    if abs(w) < 1e-9:
                        x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
                    else:
                        x += v / w * (math.sin(th + w * dt) - math.sin(th))
                        y -= v / w * (math.cos(th + w * dt) - math.cos(th))
                    self.pose[r] = (x, y, th + w * dt)
                poses, cmds = dict(self.pose), dict(self.cmd)
                if self._first_cmd_s is not None:
                    err = formation_error_m(poses["f1"][:2], poses["leader"], RHO_M, PHI_RAD)
                    self.errors.append((now - self._first_cmd_s, err))
            self._seq += 1
            stamp = time.time_ns()
            for r, (x, y, th) in poses.items():
                odom = rt.odometry(stamp, r, x, y, th, *cmds[r])
                att = struct.pack("<qqB", self._seq, stamp, 16) + bytes(16)
                self._odom[r].put(bytes(STORE.serialize_cdr(odom, ODOM)), attachment=att)

    def start(self) -> None:
        self._thread.start()

    def settled_at(self) -> float | None:
        """The first time from which the error stayed under the threshold for HOLD_S."""
        with self._lock:
            errors = list(self.errors)
        since = None
        for t, e in errors:
            if e >= THRESHOLD_M:
                since = None
            elif since is None:
                since = t
            elif t - since >= HOLD_S:
                return since
        return None

    def elapsed_s(self) -> float:
        """Seconds since the first command (0 before it)."""
        with self._lock:
            return self.errors[-1][0] if self.errors else 0.0

    def close(self) -> None:
        self.stop.set()
        self._thread.join(5.0)
        self.session.close()


def test_agents_keep_formation_with_ros2_robots_in_the_worlds_place(procs, tmp_path: Path) -> None:
    path = tmp_path / "pair.toml"
    path.write_text(PAIR)
    ep = free_endpoint()
    procs.start(synform("emulator", "--scenario", str(path), "--listen", ep))
    with Bus.client([ep], timeout_s=STARTUP_S) as probe:
        wait_for_emulator(probe, timeout_s=STARTUP_S)
    robots = StandInRobots(ep)
    try:
        robots.start()
        world = procs.start(synform("ros2", "world", "--connect", ep))
        for r in START:
            procs.start(synform("agent", "--robot", r, "--connect", ep))
        wait_until(lambda: robots.commands > 0, "a cmd_vel from an agent", STARTUP_S)
        # the world announced itself to the ROS 2 graph: its cmd_vel publishers, odom
        # subscriptions and node
        assert any("/MP/%/%/synform_world/%f1%cmd_vel/" in t for t in robots.tokens)
        assert any("/MS/%/%/synform_world/%leader%odom/" in t for t in robots.tokens)
        assert any(t.endswith("/NN/%/%/synform_world") for t in robots.tokens)
        wait_until(
            lambda: robots.settled_at() is not None or robots.elapsed_s() > SETTLE_BY_S + HOLD_S,
            "the formation settling",
            SETTLE_BY_S + HOLD_S + 30.0,
        )
        settled = robots.settled_at()
        assert settled is not None and settled <= SETTLE_BY_S, (
            f"settled at {settled}; error at the end {robots.errors[-1]}"
        )
        start_err = robots.errors[0][1]
        assert start_err > 1.0  # it had somewhere to go: 1.5 m from its slot at the start
    finally:
        robots.close()
    world.terminate()
    assert world.wait(10) == 0
    err = world.stderr.read()
    assert "commands forwarded" in err and "Traceback" not in err, err
