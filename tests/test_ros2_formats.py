"""rmw_zenoh's wire formats (world/interop/ros2_formats.py) against the examples of ros2/rmw_zenoh's
docs/design.md, and the type hashes against rosbags' ``hash_rihs01``."""
from __future__ import annotations

import struct

import pytest

from world.interop import ros2_formats as rf

pytestmark = pytest.mark.unit
rosbags = pytest.importorskip("rosbags", reason="the interop extra (rosbags) is not installed")

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"   # design.md


def store():
    from world.interop.ros_messages import typestore
    return typestore()


def test_type_hash_is_rosbags_rihs01_and_the_design_documents():
    assert store().hash_rihs01("std_msgs/msg/String") == STRING_HASH
    for typ in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseArray", "visualization_msgs/msg/MarkerArray"):
        h = store().hash_rihs01(typ)
        assert h.startswith("RIHS01_") and len(h) == 7 + 64 and int(h[7:], 16) >= 0


def test_topic_key_expressions_match_the_design_document():
    assert rf.topic_key(0, "chatter", "std_msgs/msg/String", STRING_HASH) == \
        "0/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH
    assert rf.topic_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH, namespace="/robot1") == \
        "0/robot1/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH
    h = store().hash_rihs01("nav_msgs/msg/Odometry")
    assert rf.topic_key(3, "/auv_0/odom", "nav_msgs/msg/Odometry", h) == f"3/auv_0/odom/nav_msgs::msg::dds_::Odometry_/{h}"
    with pytest.raises(ValueError):
        rf.dds_type("Odometry")
    with pytest.raises(ValueError):
        rf.topic_key(0, "/", "std_msgs/msg/String", STRING_HASH)


def test_node_token_matches_the_design_document():
    assert rf.node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "listener") == \
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    assert rf.node_token(0, "ab", 1, "n", namespace="/fleet/a") == "@ros2_lv/0/ab/1/1/NN/%/%fleet%a/n"


def test_publisher_and_subscription_tokens_match_the_design_document():
    talker = rf.entity_token(2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "MP", "talker", "/chatter",
                             "std_msgs/msg/String", STRING_HASH, rf.qos_keyexpr(depth=7))
    assert talker == ("@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
                      "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,7:,:,:,,")
    listener = rf.entity_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, "MS", "listener", "chatter",
                               "std_msgs/msg/String", STRING_HASH, rf.qos_keyexpr())
    assert listener == ("@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
                        "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,10:,:,:,,")
    with pytest.raises(ValueError):
        rf.entity_token(0, "a", 0, 1, "XX", "n", "t", "std_msgs/msg/String", STRING_HASH, "")


def test_qos_of_a_best_effort_publisher():
    # rmw's enums: best effort = 2 (reliable, the default, is left empty); transient local = 1
    assert rf.qos_keyexpr(reliability="best_effort") == "2::,10:,:,:,,"
    assert rf.qos_keyexpr(durability="transient_local", depth=1) == ":1:,1:,:,:,,"


def test_attachment_is_33_bytes_seq_timestamp_gid():
    gid = bytes(range(16))
    a = rf.attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(a) == 33
    assert a[:8] == struct.pack("<q", 7) and a[8:16] == struct.pack("<q", 1_700_000_000_123_456_789)
    assert a[16] == 16 and a[17:] == gid
    assert rf.parse_attachment(a) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        rf.attachment(1, 2, b"short")
    with pytest.raises(ValueError):
        rf.parse_attachment(a[:-1])
    with pytest.raises(ValueError):
        rf.parse_attachment(a[:16] + b"\x08" + a[17:])


def test_gids_are_stable_and_distinct():
    assert rf.gid_for("s", 0, 1) == rf.gid_for("s", 0, 1)
    assert len({rf.gid_for("s", 0, e) for e in range(50)}) == 50


def test_cdr_payload_has_the_encapsulation_header_and_round_trips():
    from world.interop import ros_messages as rm
    x = [1.5, 0.1, 0.0, 0.0, 0.0, 0.02, 10.0, -5.0, 2.0, 0.01, -0.02, 0.7]
    msg = rm.odometry(12_500_000_000, 3, x, pdiag=[0.1 * (i + 1) for i in range(12)], pxy=0.05)
    raw = rm.cdr(msg, rm.ODOM)
    assert raw[:4] == b"\x00\x01\x00\x00"           # CDR little endian, as rmw_zenoh expects
    back = store().deserialize_cdr(raw, rm.ODOM)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (12, 500_000_000)
    assert back.child_frame_id == "auv_3" and back.header.frame_id == "world_ned"
    assert (back.pose.pose.position.x, back.pose.pose.position.y, back.pose.pose.position.z) == (10.0, -5.0, 2.0)
    assert back.twist.twist.linear.x == 1.5 and back.twist.twist.angular.z == 0.02
    cov = back.pose.covariance.reshape(6, 6)
    assert cov[0, 0] == pytest.approx(0.7) and cov[1, 1] == pytest.approx(0.8) and cov[5, 5] == pytest.approx(1.2)
    assert cov[0, 1] == cov[1, 0] == 0.05


def test_quaternion_and_time_conventions():
    import math

    from world.interop.records import quat_from_euler, t_ns
    assert quat_from_euler(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0, 1.0)
    q = quat_from_euler(0.0, 0.0, math.pi / 2)
    assert q == pytest.approx((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))
    assert t_ns(12.5) == 12_500_000_000 and t_ns(0.1) == 100_000_000
