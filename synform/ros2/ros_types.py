"""The ROS 2 message types synform speaks, built and serialized with rosbags' type store
(ROS 2 Jazzy's definitions) and its CDR serializer: nothing here encodes bytes by hand."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

WORLD_FRAME = "world"

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
PATH = "nav_msgs/msg/Path"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TIME_REFERENCE = "sensor_msgs/msg/TimeReference"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
STRING = "std_msgs/msg/String"
FLOAT64 = "std_msgs/msg/Float64"
CLOCK = "rosgraph_msgs/msg/Clock"

_ZERO6X6 = np.zeros(36, dtype=np.float64)


@functools.cache
def typestore() -> Typestore:
    """ROS 2 Jazzy's message definitions (the distribution rmw_zenoh became tier 1 in)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _t(name: str) -> Any:
    return typestore().types[name]


def serialize(msg: Any) -> bytes:
    """CDR (little endian, with its 4-byte encapsulation header), as ROS 2 publishes it."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def base_link(robot: str) -> str:
    """The frame a robot's pose is of (tf's ``<robot>/base_link``)."""
    return f"{robot}/base_link"


def stamp(t_ns: int) -> Any:
    """``builtin_interfaces/Time`` of ``t_ns`` (seconds floored, so negative times keep a
    nanosecond part in [0, 1e9), as rclcpp's Time does)."""
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    return _t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def header(t_ns: int, frame_id: str = WORLD_FRAME) -> Any:
    return _t("std_msgs/msg/Header")(stamp=stamp(t_ns), frame_id=frame_id)


def quaternion_z(theta: float) -> Any:
    """The rotation by ``theta`` about z."""
    return _t("geometry_msgs/msg/Quaternion")(
        x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0)
    )


def theta_of(q: Any) -> float:
    """The heading of a rotation about z (the inverse of :func:`quaternion_z`, any norm)."""
    return 2.0 * math.atan2(q.z, q.w)


def point(x: float, y: float, z: float = 0.0) -> Any:
    return _t("geometry_msgs/msg/Point")(x=x, y=y, z=z)


def vector3(x: float, y: float, z: float) -> Any:
    return _t("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)


def pose(x: float, y: float, theta: float) -> Any:
    return _t("geometry_msgs/msg/Pose")(position=point(x, y), orientation=quaternion_z(theta))


def twist(v: float, w: float) -> Any:
    """A unicycle's velocity: ``v`` forward (linear.x), ``w`` about z (angular.z)."""
    return _t(TWIST)(linear=vector3(v, 0.0, 0.0), angular=vector3(0.0, 0.0, w))


def odometry(t_ns: int, robot: str, x: float, y: float, theta: float, v: float, w: float) -> Any:
    """Pose in ``world``, velocity in the robot's ``base_link`` (REP 105), no covariance."""
    return _t(ODOMETRY)(
        header=header(t_ns),
        child_frame_id=base_link(robot),
        pose=_t("geometry_msgs/msg/PoseWithCovariance")(
            pose=pose(x, y, theta), covariance=_ZERO6X6.copy()
        ),
        twist=_t("geometry_msgs/msg/TwistWithCovariance")(
            twist=twist(v, w), covariance=_ZERO6X6.copy()
        ),
    )


def pose_stamped(t_ns: int, x: float, y: float, theta: float) -> Any:
    return _t(POSE_STAMPED)(header=header(t_ns), pose=pose(x, y, theta))


def path(t_ns: int, rows: list[tuple[int, float, float, float]]) -> Any:
    """``nav_msgs/Path`` of ``(t_ns, x, y, theta)`` rows."""
    return _t(PATH)(header=header(t_ns), poses=[pose_stamped(*r) for r in rows])


def vector3_stamped(t_ns: int, frame_id: str, x: float, y: float, z: float) -> Any:
    return _t(VECTOR3_STAMPED)(header=header(t_ns, frame_id), vector=vector3(x, y, z))


def time_reference(t_ns: int, local_ns: int, source: str) -> Any:
    """``header.stamp`` the true time, ``time_ref`` the same instant on ``source``'s clock."""
    return _t(TIME_REFERENCE)(header=header(t_ns), time_ref=stamp(local_ns), source=source)


def tf_message(t_ns: int, poses: dict[str, tuple[float, float, float]]) -> Any:
    """``world`` → ``<robot>/base_link`` for every robot."""
    transforms = [
        _t("geometry_msgs/msg/TransformStamped")(
            header=header(t_ns),
            child_frame_id=base_link(robot),
            transform=_t("geometry_msgs/msg/Transform")(
                translation=vector3(x, y, 0.0), rotation=quaternion_z(th)
            ),
        )
        for robot, (x, y, th) in poses.items()
    ]
    return _t(TF_MESSAGE)(transforms=transforms)


SPHERE = 2
CYLINDER = 3
LINE_STRIP = 4


def marker(
    t_ns: int,
    ns: str,
    marker_id: int,
    kind: int,
    xy_theta: tuple[float, float, float],
    scale: tuple[float, float, float],
    rgba: tuple[float, float, float, float],
    points: Sequence[tuple[float, float]] = (),
) -> Any:
    """One ``visualization_msgs/Marker`` (ADD, forever) in ``world``."""
    color = _t("std_msgs/msg/ColorRGBA")
    return _t("visualization_msgs/msg/Marker")(
        header=header(t_ns),
        ns=ns,
        id=marker_id,
        type=kind,
        action=0,
        pose=pose(*xy_theta),
        scale=vector3(*scale),
        color=color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        lifetime=_t("builtin_interfaces/msg/Duration")(sec=0, nanosec=0),
        frame_locked=False,
        points=[point(px, py) for px, py in points],
        colors=[],
        texture_resource="",
        texture=_t("sensor_msgs/msg/CompressedImage")(
            header=header(0, ""), format="", data=np.zeros(0, dtype=np.uint8)
        ),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=_t("visualization_msgs/msg/MeshFile")(
            filename="", data=np.zeros(0, dtype=np.uint8)
        ),
        mesh_use_embedded_materials=False,
    )


def marker_array(markers: list[Any]) -> Any:
    return _t(MARKER_ARRAY)(markers=markers)


def string(text: str) -> Any:
    return _t(STRING)(data=text)


def float64(value: float) -> Any:
    return _t(FLOAT64)(data=value)


def clock(t_ns: int) -> Any:
    """``/clock``: what ROS 2 nodes with ``use_sim_time`` take as their time."""
    return _t(CLOCK)(clock=stamp(t_ns))
