"""`synform ros2 bridge` over a real Zenoh router: what a ROS 2 graph with rmw_zenoh on
that router would get, read here by a listener written against rmw_zenoh's design
document only (zenoh's own API, rosbags' CDR deserializer): the node's and publishers'
liveliness tokens, samples on the topic keys, rmw_zenoh's attachment on each."""

from __future__ import annotations

import struct
import threading
import time
from collections import defaultdict

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore
from runtime_procs import wait_until

from synform import wire
from synform.messages import CommandMsg, PoseMsg, StateMsg, Telemetry
from synform.ros2.bridge import Bridge
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario

pytestmark = pytest.mark.realtime
LIGHT = True  # one router and three sessions in this process: no fleet

STORE = get_typestore(Stores.ROS2_JAZZY)
ODOM_HASH = STORE.hash_rihs01("nav_msgs/msg/Odometry")
WAIT_S = 10.0  # a loopback put or a token reaches the other session in ms; 10 s is slack


def _telemetry(robot: str, t_local_s: float) -> Telemetry:
    return Telemetry(
        robot=robot, epoch=1, step=3, pid=1, t_local_s=t_local_s, action="control",
        status="fresh", error=(0.25, -0.5, 0.125), command=(0.5, 0.1), seq_used=2,
        ahead_steps=1.0, idx=0, syn_point=False, solve_ms=0.2, jitter_ms=0.0,
        pose_rtt_ms=None, tick_ms=0.0, deadline_misses=0, skipped_ticks=0, counters={},
        cpu_s=0.0, rss_mb=0.0,
    )  # fmt: skip


class RosListener:
    """The ROS side: every sample under domain 3 with its attachment, every token."""

    def __init__(self, endpoint: str) -> None:
        cfg = zenoh.Config.from_json5(
            f'{{mode: "client", connect: {{endpoints: ["{endpoint}"]}},'
            " scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}"
        )
        self.session = zenoh.open(cfg)
        self.samples: dict[str, list[tuple[bytes, bytes | None]]] = defaultdict(list)
        self.tokens: set[str] = set()
        self._lock = threading.Lock()
        self.session.declare_subscriber("3/**", self._on_sample)
        self.session.liveliness().declare_subscriber("@ros2_lv/3/**", self._on_token, history=True)

    def _on_sample(self, s: zenoh.Sample) -> None:
        att = None if s.attachment is None else s.attachment.to_bytes()
        with self._lock:
            self.samples[str(s.key_expr)].append((s.payload.to_bytes(), att))

    def _on_token(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.tokens.add(str(s.key_expr))

    def on(self, topic_chunks: str) -> list[tuple[bytes, bytes | None]]:
        with self._lock:
            return [v for k, vs in self.samples.items() if k.startswith(topic_chunks) for v in vs]


def test_the_bridge_speaks_rmw_zenoh_to_a_ros2_listener() -> None:
    endpoint = free_endpoint()
    scn = load_scenario(resolve_scenario("default"), [])
    fl = scn.fleet
    stop = threading.Event()
    with Bus.router([endpoint]) as _router, Bus.client([endpoint]) as fleet:
        ros = RosListener(endpoint)
        with Bus.client([endpoint]) as bus:
            bridge = Bridge(bus, scn, domain=3)
            worker = threading.Thread(target=bridge.run, args=(stop,), daemon=True)
            worker.start()
            zid = bus.session_id()
            node = f"@ros2_lv/3/{zid}/0/0/NN/%/%/synform_bridge"
            wait_until(lambda: node in ros.tokens, "the node's token", WAIT_S)
            odom_token = (
                f"@ros2_lv/3/{zid}/0/1/MP/%/%/synform_bridge/%leader%odom/"
                f"nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}/::,10:,:,:,,"
            )
            # 5 publishers per robot, /tf and /clock, each announced
            wait_until(lambda: len(ros.tokens) == 1 + 5 * len(scn.robots) + 2, "tokens", WAIT_S)
            assert odom_token in ros.tokens
            # a query's round trip travels behind the bridge's subscriptions: once it is
            # answered the router holds them, and the fleet's puts below reach the bridge
            assert bus.get(wire.key_scenario(fl), WAIT_S) == []
            pose = PoseMsg("leader", 1.5, -2.25, 0.75, t_s=12.3, velocity=(0.4, 0.05))
            t0 = time.time_ns()
            for _ in range(3):
                fleet.put(wire.key_pose(fl, "leader"), wire.encode_pose(pose))
            fleet.put(wire.key_cmd(fl, "f1"), wire.encode_cmd(CommandMsg("f1", 1, 3, 0.5, 0.1)))
            traj = np.array([[0.0, 0.0, 0.0, 0.5, 0.0], [0.05, 0.0, 0.0, 0.5, 0.0]])
            state = StateMsg("f2", 1, 4, 3.0, 0.1, traj)
            fleet.put(wire.key_tx(fl, "f2"), wire.encode_state(state))
            fleet.put(wire.key_telemetry(fl, "f3"), wire.encode_telemetry(_telemetry("f3", -2.5)))
            fleet.put(
                wire.key_pose(fl, "nobody"), wire.encode_pose(PoseMsg("nobody", 0, 0, 0, 1.0))
            )
            fleet.put(wire.key_cmd(fl, "f1"), b"\x92garbage")

            odom_key = f"3/leader/odom/nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}"
            wait_until(lambda: len(ros.on(odom_key)) == 3, "three odometry samples", WAIT_S)
            wait_until(lambda: ros.on("3/f3/local_clock/"), "the local clock", WAIT_S)
            wait_until(lambda: bridge.drops.counts["cmd_malformed"] == 1, "a counted drop")
            stop.set()
            worker.join(WAIT_S)

    seqs = []
    gid = None
    for raw, att in ros.on(odom_key):
        msg = STORE.deserialize_cdr(raw, "nav_msgs/msg/Odometry")
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 300_000_000)
        assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == (1.5, -2.25)
        assert msg.child_frame_id == "leader/base_link"
        assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.4, 0.05)
        assert att is not None and len(att) == 33 and att[16] == 16
        seq, stamp_ns = struct.unpack("<qq", att[:16])
        seqs.append(seq)
        assert t0 - 1e9 <= stamp_ns <= time.time_ns()  # the source's wall clock, ns
        gid = gid or att[17:]
        assert att[17:] == gid  # one publisher, one GID
    assert seqs == [1, 2, 3]
    ((raw, _),) = ros.on("3/tf/tf2_msgs::msg::dds_::TFMessage_/")[:1]
    (tf,) = STORE.deserialize_cdr(raw, "tf2_msgs/msg/TFMessage").transforms
    assert tf.child_frame_id == "leader/base_link" and tf.transform.translation.x == 1.5
    ((raw, _),) = ros.on("3/clock/rosgraph_msgs::msg::dds_::Clock_/")  # one round, one tick
    clock = STORE.deserialize_cdr(raw, "rosgraph_msgs/msg/Clock").clock
    assert (clock.sec, clock.nanosec) == (12, 300_000_000)
    ((raw, _),) = ros.on("3/f1/cmd_vel/geometry_msgs::msg::dds_::Twist_/")
    twist = STORE.deserialize_cdr(raw, "geometry_msgs/msg/Twist")
    assert (twist.linear.x, twist.angular.z) == (0.5, 0.1)
    ((raw, _),) = ros.on("3/f2/plan/nav_msgs::msg::dds_::Path_/")
    path = STORE.deserialize_cdr(raw, "nav_msgs/msg/Path")
    assert [p.pose.position.x for p in path.poses] == [0.0, 0.05]
    stamps = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in path.poses]
    assert stamps[1] - stamps[0] == 100_000_000  # one period apart
    ((raw, _),) = ros.on("3/f3/local_clock/sensor_msgs::msg::dds_::TimeReference_/")
    ref = STORE.deserialize_cdr(raw, "sensor_msgs/msg/TimeReference")
    assert (ref.time_ref.sec, ref.time_ref.nanosec, ref.source) == (-3, 500_000_000, "f3")
    ((raw, _),) = ros.on("3/f3/formation_error/geometry_msgs::msg::dds_::Vector3Stamped_/")
    err = STORE.deserialize_cdr(raw, "geometry_msgs/msg/Vector3Stamped")
    assert (err.vector.x, err.vector.y, err.vector.z) == (0.25, -0.5, 0.125)
    assert bridge.drops.counts["pose_unknown_robot"] == 1
    ros.session.close()
