"""rmw_zenoh's wire format, as its design document states it (ros2/rmw_zenoh
``docs/design.md`` at commit 2feea92b2e423b74ae2a4c0171c56ac851db45af, attachments of
fixed layout; docs/ros2.md): the key expression of a topic, the
liveliness tokens through which the graph is discovered, the attachment of every sample.
Pure: strings and bytes in, strings and bytes out."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import xxhash

from synform.ros2.ros_types import typestore

ADMIN_SPACE = "@ros2_lv"  # liveliness tokens live under this hermetic prefix
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB")  # sequence number, source timestamp (ns), GID length


def dds_type_name(msgtype: str) -> str:
    """``nav_msgs/msg/Odometry`` → ``nav_msgs::msg::dds_::Odometry_`` (the type's DDS name
    when encoded in CDR)."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def type_hash(msgtype: str) -> str:
    """The REP-2016 type hash (``RIHS01_<sha256>``) of the type's description."""
    return typestore().hash_rihs01(msgtype)


def topic_key(domain: int, topic: str, msgtype: str) -> str:
    """``<domain_id>/<fully qualified name>/<type name>/<type hash>``, the name's leading
    slash stripped: only publishers and subscriptions of one domain, name, type and type
    definition meet."""
    return f"{domain}/{topic.strip('/')}/{dds_type_name(msgtype)}/{type_hash(msgtype)}"


def mangle(name: str) -> str:
    """Every ``/`` becomes ``%`` (an empty name, or the root namespace ``/``: ``%``)."""
    return name.replace("/", "%") or "%"


@dataclass(frozen=True)
class Qos:
    """A ROS 2 QoS profile, as far as rmw_zenoh encodes it (deadline, lifespan and the
    liveliness lease stay at rmw_zenoh's defaults: infinite). Values are rmw's enums:
    reliability 1 reliable / 2 best effort; durability 1 transient local / 2 volatile;
    history 1 keep last / 2 keep all."""

    depth: int = 42
    reliability: int = 1
    durability: int = 2
    history: int = 1


RMW_ZENOH_DEFAULT = Qos()  # keep last 42, reliable, volatile


def qos_keyexpr(qos: Qos) -> str:
    """The compact QoS of a token: each field that differs from rmw_zenoh's default,
    ``reliability:durability:history,depth:deadline s,ns:lifespan s,ns:liveliness,lease s,ns``
    (a field left at its default is empty)."""

    def field(value: int, default: int) -> str:
        return "" if value == default else str(value)

    d = RMW_ZENOH_DEFAULT
    return (
        f"{field(qos.reliability, d.reliability)}:{field(qos.durability, d.durability)}:"
        f"{field(qos.history, d.history)},{field(qos.depth, d.depth)}:,:,:,,"
    )


@dataclass(frozen=True)
class Node:
    """A ROS 2 node as rmw_zenoh announces it: its session's Zenoh id and its id there."""

    domain: int
    zid: str  # the Zenoh session id, lowercase hex
    node_id: int
    name: str
    namespace: str = "/"
    enclave: str = "/"

    def _prefix(self, entity_id: int, kind: str) -> str:
        return (
            f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/"
            f"{mangle(self.enclave)}/{mangle(self.namespace)}/{mangle(self.name)}"
        )

    def token(self) -> str:
        """The node's liveliness token (entity id = node id, kind ``NN``)."""
        return self._prefix(self.node_id, NODE)

    def entity_token(self, entity_id: int, kind: str, topic: str, msgtype: str, qos: Qos) -> str:
        """A publisher's (``MP``) or subscription's (``MS``) liveliness token."""
        return (
            f"{self._prefix(entity_id, kind)}/{mangle(topic)}/{dds_type_name(msgtype)}/"
            f"{type_hash(msgtype)}/{qos_keyexpr(qos)}"
        )


def gid(token: str) -> bytes:
    """An entity's GID: the 128-bit XXH3 hash of its liveliness token, low 64 bits then high
    64 bits, each little endian (as rmw_zenoh copies the two halves on a little-endian
    host)."""
    h = xxhash.xxh3_128_intdigest(token.encode())
    return (h & (2**64 - 1)).to_bytes(8, "little") + (h >> 64).to_bytes(8, "little")


def attachment(seq: int, source_timestamp_ns: int, source_gid: bytes) -> bytes:
    """A sample's attachment: sequence number (int64 LE), source timestamp (ns since the
    UNIX epoch, int64 LE), the GID's length (one byte, 16), the GID."""
    if len(source_gid) != GID_SIZE:
        raise ValueError(f"source_gid: {len(source_gid)} bytes, expected {GID_SIZE}")
    return _ATTACHMENT.pack(seq, source_timestamp_ns, GID_SIZE) + source_gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence number, source timestamp ns, GID)`` of an attachment; ValueError for one
    of any other shape."""
    if len(data) != _ATTACHMENT.size + GID_SIZE:
        raise ValueError(f"attachment: {len(data)} bytes, expected {_ATTACHMENT.size + GID_SIZE}")
    seq, stamp_ns, n = _ATTACHMENT.unpack_from(data)
    if n != GID_SIZE:
        raise ValueError(f"attachment: GID length {n}, expected {GID_SIZE}")
    return seq, stamp_ns, data[_ATTACHMENT.size :]
