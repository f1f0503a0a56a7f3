"""rmw_zenoh's wire format as its design document prints it (ros2/rmw_zenoh docs/design.md,
commit 2feea92b): the key expressions and liveliness tokens below are copied from that
document's examples of demo_nodes_cpp, and a payload is CDR that rosbags' own deserializer
reads. No ROS 2 runs here: these are the document's captures, not a live graph."""

from __future__ import annotations

import struct

import pytest
from rosbags.typesys import Stores, get_typestore

from synform.ros2 import ros_types as rt
from synform.ros2.rmw_zenoh import (
    Node,
    Qos,
    attachment,
    dds_type_name,
    gid,
    parse_attachment,
    qos_keyexpr,
    topic_key,
)

STRING = "std_msgs/msg/String"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


def test_topic_key_expressions_are_the_documents_examples() -> None:
    assert topic_key(0, "/chatter", STRING) == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert topic_key(0, "/robot1/chatter", STRING) == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )


def test_message_types_map_to_their_dds_names() -> None:
    assert dds_type_name("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_"
    assert dds_type_name("geometry_msgs/msg/Twist") == "geometry_msgs::msg::dds_::Twist_"


def test_node_and_topic_liveliness_tokens_are_the_documents_examples() -> None:
    listener = Node(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "listener")
    assert listener.token() == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    assert listener.entity_token(10, "MS", "/chatter", STRING, Qos(depth=10)) == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,"
    )
    talker = Node(2, "8b20917502ee955ac4476e0266340d5c", 0, "talker")
    assert talker.entity_token(10, "MP", "/chatter", STRING, Qos(depth=7)) == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
    )


def test_a_namespaced_topic_and_a_latched_profile_are_mangled_and_encoded() -> None:
    node = Node(0, "0123456789abcdef0123456789abcdef", 3, "synform_bridge", namespace="/fleet")
    token = node.entity_token(4, "MP", "/fleet/f1/odom", "nav_msgs/msg/Odometry", Qos(1, 1, 1))
    parts = token.split("/")
    assert parts[:9] == [
        "@ros2_lv", "0", "0123456789abcdef0123456789abcdef", "3", "4", "MP", "%", "%fleet",
        "synform_bridge",
    ]  # fmt: skip
    assert parts[9] == "%fleet%f1%odom" and parts[10] == "nav_msgs::msg::dds_::Odometry_"
    assert parts[12] == ":1:,1:,:,:,,"  # transient local (1), depth 1; the rest default
    assert qos_keyexpr(Qos(depth=42)) == "::,:,:,:,,"  # all of rmw_zenoh's defaults
    assert qos_keyexpr(Qos(depth=5, reliability=2, history=2)) == "2::2,5:,:,:,,"


def test_the_gid_is_the_xxh3_128_of_the_token_low_half_first() -> None:
    # XXH3-128 of the empty input (seed 0) is 99aa06d3014798d8 6001c324468d497f (high, low)
    assert gid("") == bytes.fromhex("7f498d4624c30160d8984701d306aa99")
    a = gid("@ros2_lv/0/x/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/h/::,10:,:,:,,")
    assert len(a) == 16 and a != gid("@ros2_lv/0/x/0/2/MP/%/%/n/%t/x/h/::,10:,:,:,,")


def test_the_attachment_is_seq_stamp_gid_length_and_gid_little_endian() -> None:
    g = bytes(range(16))
    att = attachment(7, 1_700_000_000_123_456_789, g)
    assert len(att) == 33
    assert struct.unpack("<q", att[:8]) == (7,)
    assert struct.unpack("<q", att[8:16]) == (1_700_000_000_123_456_789,)
    assert att[16] == 16 and att[17:] == g
    assert parse_attachment(att) == (7, 1_700_000_000_123_456_789, g)
    for bad in (att[:-1], att[:16] + b"\x0f" + g, att + b"\0"):
        with pytest.raises(ValueError, match="attachment"):
            parse_attachment(bad)
    with pytest.raises(ValueError, match="source_gid"):
        attachment(1, 0, b"\0" * 15)


def test_a_payload_is_cdr_that_rosbags_reads() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    raw = rt.serialize(rt.odometry(1_500_000_000, "f1", 1.25, -2.5, 0.3, 0.4, -0.1))
    assert raw[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation, as rmw sends
    msg = store.deserialize_cdr(raw, "nav_msgs/msg/Odometry")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == (1.25, -2.5)
    assert rt.theta_of(msg.pose.pose.orientation) == pytest.approx(0.3, abs=1e-15)
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.4, -0.1)
