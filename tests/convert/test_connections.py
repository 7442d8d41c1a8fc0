"""Connections across encodings: names, definitions, hashes and metadata as rosbags-convert gives them."""

from __future__ import annotations

import pytest
from recordings import ROS1_STORE, ROS2_STORE, SCAN

from scanbatch.convert import Converter, Unconvertible, UnconvertibleError
from scanbatch.io import Connection
from scanbatch.latching import LATCHED_QOS

HUMBLE_LASERSCAN_HASH = ROS2_STORE.hash_rihs01(SCAN)


def _ros1(topic: str, msgtype: str, cid: int = 1, latching: str = "0", callerid: str = "/node") -> Connection:
    text, md5 = ROS1_STORE.generate_msgdef(msgtype, ros_version=1)
    return Connection(
        cid,
        topic,
        msgtype.replace("/msg/", "/"),
        "ros1",
        text,
        "ros1msg",
        md5,
        {"callerid": callerid, "latching": latching},
    )


def _ros2(topic: str, msgtype: str, cid: int = 1, qos: str = "[]", text: str | None = None) -> Connection:
    if text is None:
        text = ROS2_STORE.generate_msgdef(msgtype, ros_version=2)[0]
    return Connection(cid, topic, msgtype, "cdr", text, "ros2msg", "", {"offered_qos_profiles": qos})


def test_ros1_scan_becomes_the_ros2_type_rosbag2_knows():
    plan = Converter("cdr", "rosbag2").plan(_ros1("/scan", SCAN, latching="0"))
    c = plan.connection
    assert (c.msgtype, c.encoding, c.schema_encoding) == (SCAN, "cdr", "ros2msg")
    assert c.digest == HUMBLE_LASERSCAN_HASH
    assert c.msgdef.startswith("std_msgs/Header header\nfloat32 angle_min\n")
    assert "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id" in c.msgdef and "seq" not in c.msgdef
    assert dict(c.metadata) == {"offered_qos_profiles": "[]"} and c.native is None


def test_latched_ros1_topics_get_rosbags_converts_transient_local_profile():
    converter = Converter("cdr", "rosbag2")
    plan = converter.plan(_ros1("/tf_static", "tf2_msgs/msg/TFMessage", latching="1"))
    assert plan.connection.metadata["offered_qos_profiles"] == LATCHED_QOS
    assert plan.connection.digest == ROS2_STORE.hash_rihs01("tf2_msgs/msg/TFMessage")
    assert converter.notes == ["ROS1 -> ROS 2: header.seq and callerid have no place in ROS 2 and are not carried"]


def test_publishers_of_one_topic_become_one_topic_latched_if_any():
    converter = Converter("cdr", "mcap")
    a, b = _ros1("/rosout", "std_msgs/msg/String", 1, "0", "/a"), _ros1("/rosout", "std_msgs/msg/String", 2, "1", "/b")
    converter.prepare([a, b])
    plans = [converter.plan(c).connection for c in (a, b)]
    assert plans[0].metadata == plans[1].metadata == {"offered_qos_profiles": LATCHED_QOS}
    assert plans[0].msgdef == plans[1].msgdef and [p.id for p in plans] == [1, 2]


def test_in_a_stream_the_first_publisher_decides_and_a_disagreement_is_noted():
    converter = Converter("cdr", "mcap")
    first = converter.plan(_ros1("/rosout", "std_msgs/msg/String", 1, "0")).connection
    later = converter.plan(_ros1("/rosout", "std_msgs/msg/String", 2, "1")).connection
    assert first.metadata == later.metadata == {"offered_qos_profiles": "[]"}
    assert any("disagree on latching; the ROS 2 topic takes the first's (not latched)" in n for n in converter.notes)


def test_tf_tfmessage_is_renamed_as_rosbags_convert_does():
    text = "geometry_msgs/TransformStamped[] transforms\n" + "=" * 80 + "\n" + _transform_stamped()
    old = Connection(1, "/tf", "tf/tfMessage", "ros1", text, "ros1msg", "", {"latching": "0"})
    c = Converter("cdr", "rosbag2").plan(old).connection
    assert c.msgtype == "tf2_msgs/msg/TFMessage" and c.digest == ROS2_STORE.hash_rihs01("tf2_msgs/msg/TFMessage")


def _transform_stamped() -> str:
    text = ROS1_STORE.generate_msgdef("geometry_msgs/msg/TransformStamped", ros_version=1)[0]
    return "MSG: geometry_msgs/TransformStamped\n" + text


@pytest.mark.parametrize("msgtype", [SCAN, "tf2_msgs/msg/TFMessage", "std_msgs/msg/String", "nav_msgs/msg/Odometry"])
def test_ros2_types_become_ros1_with_noetics_md5sum(msgtype):
    converter = Converter("ros1", "rosbag1")
    c = converter.plan(_ros2("/x", msgtype)).connection
    text, md5 = ROS1_STORE.generate_msgdef(msgtype, ros_version=1)
    assert (c.msgtype, c.encoding, c.schema_encoding) == (msgtype.replace("/msg/", "/"), "ros1", "ros1msg")
    assert c.digest == md5 and c.msgdef == text
    assert dict(c.metadata) == {"latching": "0"}  # and no callerid
    assert not any("md5sum" in n for n in converter.notes)


@pytest.mark.parametrize(
    ("family", "qos", "latching"),
    [
        ("rosbag1", LATCHED_QOS, "1"),
        ("rosbag1", "- durability: 1\n  history: 3\n", "1"),
        ("rosbag1", "- durability: volatile\n", "0"),
        ("mcap", LATCHED_QOS, "true"),  # MCAP's ros1 profile
        ("mcap", "", "false"),
    ],
)
def test_transient_local_becomes_latching(family, qos, latching):
    c = Converter("ros1", family).plan(_ros2("/tf_static", "tf2_msgs/msg/TFMessage", qos=qos)).connection
    assert dict(c.metadata) == {"latching": latching}


def test_a_ros2_type_whose_field_names_differ_from_ros1_is_noted():
    converter = Converter("ros1", "rosbag1")
    c = converter.plan(_ros2("/camera/info", "sensor_msgs/msg/CameraInfo")).connection
    (note,) = [n for n in converter.notes if "md5sum" in n]
    assert note.startswith(
        f"sensor_msgs/msg/CameraInfo: its ROS1 md5sum from the recording's ROS 2 definition ({c.digest})"
    )
    assert "c9a58c1b0b154e0e6da7578cb991d214" in note


def test_bounded_fields_are_unbounded_in_ros1():
    converter = Converter("ros1", "rosbag1")
    text = "string<=5 name\nint32[<=3] values\nint32[2] pair"
    c = converter.plan(_ros2("/b", "x_msgs/msg/Bounded", text=text)).connection
    assert c.msgdef == "string name\nint32[] values\nint32[2] pair\n"
    assert any("bounded strings and sequences are unbounded" in n for n in converter.notes)


def test_a_type_without_definition_comes_from_rosbags_store_and_is_noted():
    converter = Converter("ros1", "rosbag1")
    c = converter.plan(_ros2("/scan", SCAN, text="")).connection
    assert c.digest == ROS1_STORE.generate_msgdef(SCAN, ros_version=1)[1]
    assert any("holds no definition of it; rosbags' ros2_humble one is used" in n for n in converter.notes)


@pytest.mark.parametrize(
    ("connection", "why"),
    [
        (Connection(1, "/w", "x_msgs/msg/W", "cdr", "wstring w", "ros2msg"), "rosbags cannot build its type"),
        (Connection(1, "/p", "x_msgs/msg/P", "cdr", "int32 [a", "ros2msg"), "its definition does not parse"),
        (Connection(1, "/n", "x_msgs/msg/Nowhere", "cdr", "", ""), "the recording holds no definition of it"),
        (Connection(1, "/o", "x_msgs/msg/Other", "cdr", "int32 a", "ros2msg"), None),  # fine
        (Connection(1, "/s", "", "cdr", "", ""), "no schema, so no type to convert"),
    ],
)
def test_types_that_cannot_be_converted_say_why(connection, why):
    converter = Converter("ros1", "rosbag1")
    if why is None:
        assert converter.plan(connection).connection.msgdef == "int32 a\n"
        return
    with pytest.raises(Unconvertible) as err:
        converter.plan(connection)
    assert str(err.value).startswith(why) and "\n" not in str(err.value)
    with pytest.raises(Unconvertible):  # decided once: the same answer from the cache
        converter.plan(connection)


def test_unconvertible_error_names_every_topic_in_one_line():
    problems = [
        (Connection(1, "/w", "x_msgs/msg/W", "cdr", "", ""), "rosbags cannot build its type (Type 'x' is unknown)"),
        (Connection(2, "/pb", "foo.Bar", "protobuf", "", ""), "protobuf messages"),
    ]
    message = str(UnconvertibleError(problems, "ros1"))
    assert message == (
        "cannot convert to ROS1 messages: /w (x_msgs/msg/W: rosbags cannot build its type (Type 'x' is unknown)); "
        "/pb (foo.Bar: protobuf messages); leave them out with --skip-unconvertible"
    )


def test_what_needs_conversion():
    converter = Converter("cdr", "mcap")
    assert converter.needs(_ros1("/a", SCAN))
    assert not converter.needs(_ros2("/a", SCAN))
    assert not converter.needs(Connection(1, "/j", "x", "json", "", ""))  # not a ROS encoding: MCAP holds it
    with pytest.raises(ValueError, match="needs no conversion"):
        converter.plan(_ros2("/a", SCAN))


def test_a_bag_cannot_hold_other_encodings():
    converter = Converter("ros1", "rosbag1")
    assert not converter.needs(_ros1("/a", SCAN))
    json = Connection(1, "/j", "x", "json", "", "")
    assert converter.needs(json)
    with pytest.raises(Unconvertible, match=r"^json messages, which a ROS bag cannot hold$"):
        converter.plan(json)
