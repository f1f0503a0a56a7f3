"""`synform ros2 world`'s protocol towards the agents and the ROS 2 side, in one process
over a real router: poses from motion capture (PoseStamped) answer the agents' queries and
poses delivered ahead, commands go out as cmd_vel, and bad ROS 2 input is a counted drop."""

from __future__ import annotations

import threading

import pytest
from rosbags.typesys import Stores, get_typestore
from runtime_procs import wait_until

from synform import wire
from synform.messages import CommandMsg
from synform.ros2 import ros_types as rt
from synform.ros2.rmw_zenoh import topic_key
from synform.ros2.ros_world import RosWorld
from synform.runtime.transport import Bus, free_endpoint
from synform.scenario.loading import scenario_from_dict

pytestmark = pytest.mark.realtime
LIGHT = True  # one router and a few sessions in this process: no fleet

STORE = get_typestore(Stores.ROS2_JAZZY)
WAIT_S = 10.0  # loopback puts, queries and tokens take ms; 10 s is slack
SCN = {
    "name": "mocap_pair",
    "duration_s": 5.0,
    "robots": {
        "leader": {"reference": {"v_mps": 0.5, "w_radps": 0.0}},
        "f1": {"pose": {"x_m": -1.0, "y_m": 0.0, "theta_deg": 0.0}, "leader": "leader",
               "rho_m": 1.0, "phi_deg": 0.0},
    },
}  # fmt: skip


def _mocap(bus: Bus, robot: str, x: float, y: float, th: float) -> None:
    raw = rt.serialize(rt.pose_stamped(0, x, y, th))
    bus.put(topic_key(0, f"/{robot}/pose", rt.POSE_STAMPED), raw)


def test_motion_capture_poses_answer_the_agents_and_commands_become_cmd_vel() -> None:
    ep = free_endpoint()
    scn = scenario_from_dict(SCN)
    fleet = scn.fleet
    stop = threading.Event()
    twists: list[tuple[str, float, float]] = []
    with Bus.router([ep]), Bus.client([ep]) as robots, Bus.client([ep]) as agents:
        for r in scn.robots:
            key = topic_key(0, f"/{r}/cmd_vel", rt.TWIST)
            robots.subscribe(key, lambda k, p, r=r: twists.append(
                (r, *(lambda m: (m.linear.x, m.angular.z))(STORE.deserialize_cdr(p, rt.TWIST)))
            ))  # fmt: skip
        with Bus.client([ep]) as bus:
            world = RosWorld(bus, scn, domain=0, mocap=True)
            runner = threading.Thread(target=world.run, args=(stop,), daemon=True)
            runner.start()
            assert agents.get(wire.key_scenario(fleet), WAIT_S) == []  # a barrier (no emulator)
            # bad input from the ROS 2 side: not CDR, a NaN pose
            robots.put(topic_key(0, "/f1/pose", rt.POSE_STAMPED), b"\x00\x01\x00\x00\x07")
            _mocap(robots, "f1", float("nan"), 0.0, 0.0)
            wait_until(lambda: world.drops.counts["ros_pose_not_finite"] == 1, "a NaN drop")
            assert world.drops.counts["ros2_bad_cdr"] == 1
            agents.put(wire.key_cmd(fleet, "f1"), wire.encode_cmd(CommandMsg("f1", 1, 0, 1, 0)))
            wait_until(lambda: world.drops.counts["cmd_before_start"] == 1, "an early command")
            # the run starts when every agent is alive and every robot has a pose
            for r in scn.robots:
                agents.token(wire.key_alive(fleet, f"agent/{r}"))
            _mocap(robots, "leader", 0.5, 0.25, 0.1)
            _mocap(robots, "f1", -1.0, 0.0, 0.0)
            replies: list = []
            wait_until(lambda: replies.extend(agents.get(wire.key_pose(fleet, "f1"), 1.0))
                       or replies, "a pose reply", WAIT_S)  # fmt: skip
            pose = wire.decode_pose(replies[0][1])
            assert (pose.robot, pose.x_m, pose.y_m, pose.theta_rad) == ("f1", -1.0, 0.0, 0.0)
            assert pose.velocity == (0.0, 0.0) and pose.sensed == ()
            ahead: list = []
            agents.subscribe(wire.key_pose_next(fleet, "leader"),
                             lambda k, p: ahead.append(wire.decode_pose(p)))  # fmt: skip
            assert agents.get(wire.key_scenario(fleet), WAIT_S) == []  # the subscription is in
            cmd = CommandMsg("leader", 1, 7, 0.5, 0.05, next_in_s=0.05)
            agents.put(wire.key_cmd(fleet, "leader"), wire.encode_cmd(cmd))
            wait_until(lambda: ahead, "a pose delivered ahead", WAIT_S)
            (p,) = ahead
            assert (p.step, p.x_m, p.y_m, p.velocity) == (8, 0.5, 0.25, (0.5, 0.05))
            assert p.theta_rad == pytest.approx(0.1, abs=1e-15)
            wait_until(lambda: ("leader", 0.5, 0.05) in twists, "the leader's cmd_vel", WAIT_S)
            stop.set()
            runner.join(WAIT_S)
    assert world.forwarded == 1 and ("f1", 1.0, 0.0) not in twists  # the early one was not
