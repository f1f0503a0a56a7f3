"""A ROS 2 node on a synform Zenoh session, speaking rmw_zenoh's format (rmw_zenoh.py):
its liveliness tokens announce the node and each publisher and subscription to a ROS 2
graph on the same router; its samples are CDR with rmw_zenoh's attachment."""

from __future__ import annotations

import logging
import struct
import time
from collections.abc import Callable
from typing import Any

from rosbags.serde import SerdeError

from synform.ros2 import ros_types as rt
from synform.ros2.rmw_zenoh import PUBLISHER, SUBSCRIPTION, Node, Qos, attachment, gid, topic_key
from synform.runtime.drop_log import DropLog
from synform.runtime.transport import Bus

log = logging.getLogger("synform.ros2")

# what rosbags' deserializer raises for bytes that are not CDR of the type (it wraps most
# in SerdeError)
_BAD_CDR = (SerdeError, ValueError, IndexError, KeyError, struct.error, UnicodeDecodeError)
SENSOR_QOS = Qos(depth=10)  # reliable, volatile, keep last 10: rclcpp's default profile


class RosPublisher:
    """One topic: ``publish(msg)`` serializes it and puts it with the next sequence number,
    the wall clock's time (rmw_zenoh's source timestamp, ns since the epoch) and its GID."""

    def __init__(self, bus: Bus, key: str, token: str) -> None:
        self.key = key
        self.token = token
        self.gid = gid(token)
        self._pub = bus.publisher(key, droppable=True)  # a viewer's data: never block control
        self._seq = 0
        bus.token(token)

    def publish(self, msg: Any) -> None:
        self._seq += 1
        self._pub.put(rt.serialize(msg), attachment(self._seq, time.time_ns(), self.gid))

    @property
    def sent(self) -> int:
        return self._seq


class RosNode:
    """A node of ``name`` on ``bus``'s session (entity id 0; its publishers and
    subscriptions take ids 1, 2, ...)."""

    def __init__(self, bus: Bus, domain: int, name: str, drops: DropLog | None = None) -> None:
        self._bus = bus
        self.node = Node(domain, bus.session_id(), 0, name)
        self._ids = 0
        self.drops = drops or DropLog(log)
        bus.token(self.node.token())

    def _next_id(self) -> int:
        self._ids += 1
        return self._ids

    def publisher(self, topic: str, msgtype: str, qos: Qos = SENSOR_QOS) -> RosPublisher:
        token = self.node.entity_token(self._next_id(), PUBLISHER, topic, msgtype, qos)
        return RosPublisher(self._bus, topic_key(self.node.domain, topic, msgtype), token)

    def subscribe(
        self, topic: str, msgtype: str, callback: Callable[[Any], None], qos: Qos = SENSOR_QOS
    ) -> None:
        """``callback(message)`` for each sample on ``topic`` (on Zenoh's thread: keep it
        short); a payload that is not CDR of ``msgtype`` is a counted drop."""
        self._bus.token(self.node.entity_token(self._next_id(), SUBSCRIPTION, topic, msgtype, qos))
        store = rt.typestore()

        def on_sample(key: str, payload: bytes) -> None:
            try:
                msg = store.deserialize_cdr(payload, msgtype)
            except _BAD_CDR:
                self.drops.drop("ros2_bad_cdr", f"{topic}: {len(payload)} bytes")
                return
            callback(msg)

        self._bus.subscribe(topic_key(self.node.domain, topic, msgtype), on_sample)
