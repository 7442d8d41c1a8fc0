"""``when`` conditions read from recorded messages: std_msgs data, ``field: a.b`` of any type from the recording's
own definition (ros1 and cdr), the tests, and what is refused (once per connection, exit 2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml
from recordings import ROS1_STORE, ROS2_STORE

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.chain.follow import Followed
from scanbatch.errors import EXIT_USAGE, ScanbatchError
from scanbatch.io import Connection, RawMessage

MODE = "my_msgs/msg/Mode"
MODE_TEXT = "string name\nfloat32 level\nint16 code\nbool[] flags\nstd_msgs/Header header\n"


def store(encoding: str):
    return ROS1_STORE if encoding == "ros1" else ROS2_STORE


def connection(topic: str, msgtype: str, encoding: str, msgdef: str | None = None, cid: int = 1) -> Connection:
    """A connection as a recording stores it: its definition written out by rosbags (or ``msgdef``)."""
    if msgdef is None:
        text, _ = store(encoding).generate_msgdef(msgtype, ros_version=1 if encoding == "ros1" else 2)
    else:
        text = msgdef
    name = msgtype.replace("/msg/", "/") if encoding == "ros1" else msgtype
    schema = "ros1msg" if encoding == "ros1" else "ros2msg"
    return Connection(cid, topic, name, encoding, text, schema)


def payload(msgtype: str, encoding: str, typestore=None, **values) -> bytes:
    typestore = typestore or store(encoding)
    message = typestore.types[msgtype](**values)
    if encoding == "ros1":
        return bytes(typestore.serialize_ros1(message, msgtype))
    return bytes(typestore.serialize_cdr(message, msgtype))


def chain_with(when: dict) -> FilterChain:
    entry = {"name": "r", "type": "laser_filters/LaserScanRangeFilter", "when": when}
    return FilterChain(parse_chain(yaml.safe_dump({"scan_filter_chain": [entry]}), "chain.yaml"))


def follow(when: dict, conn: Connection, messages: list[tuple[int, bytes]]) -> np.ndarray:
    """The condition's value at log times 0..len(messages) (message k at time k, then time k + 0.5 between)."""
    chain = chain_with(when)
    followed = Followed([chain])
    assert followed.watch(conn)
    for time, data in messages:
        followed.add(RawMessage(conn, time, time, data))
    followed.check({conn.topic: conn})
    timeline = followed.timelines[chain.conditions()[0]]
    return timeline.at(np.array([t for t, _ in messages], np.int64))


@pytest.mark.parametrize("encoding", ["ros1", "cdr"])
def test_std_msgs_data_of_every_kind(encoding: str) -> None:
    bool_conn = connection("/dock", "std_msgs/msg/Bool", encoding)
    data = [(t, payload("std_msgs/msg/Bool", encoding, data=v)) for t, v in enumerate([False, True, True, False])]
    assert follow({"topic": "/dock", "equals": True}, bool_conn, data).tolist() == [False, True, True, False]
    assert follow({"topic": "/dock", "equals": False}, bool_conn, data).tolist() == [True, False, False, True]
    string = connection("/mode", "std_msgs/msg/String", encoding)
    data = [(t, payload("std_msgs/msg/String", encoding, data=v)) for t, v in enumerate(["idle", "dock", "charge"])]
    assert follow({"topic": "/mode", "in": ["dock", "charge"]}, string, data).tolist() == [False, True, True]
    for kind in ("Int8", "UInt16", "Int32", "UInt64", "Int64"):
        ints = connection("/n", f"std_msgs/msg/{kind}", encoding)
        data = [(t, payload(f"std_msgs/msg/{kind}", encoding, data=v)) for t, v in enumerate([0, 3, 7, 12])]
        assert follow({"topic": "/n", "above": 2, "below": 12}, ints, data).tolist() == [False, True, True, False]
        assert follow({"topic": "/n", "equals": 7}, ints, data).tolist() == [False, False, True, False]
    floats = connection("/speed", "std_msgs/msg/Float32", encoding)
    data = [(t, payload("std_msgs/msg/Float32", encoding, data=v)) for t, v in enumerate([0.1, 0.3, float("nan")])]
    # float32 fields compare in float32: 0.1 is the float32 the robot published, NaN equals nothing
    assert follow({"topic": "/speed", "equals": 0.1}, floats, data).tolist() == [True, False, False]
    assert follow({"topic": "/speed", "below": 0.2}, floats, data).tolist() == [True, False, False]
    doubles = connection("/speed", "std_msgs/msg/Float64", encoding)
    data = [(t, payload("std_msgs/msg/Float64", encoding, data=v)) for t, v in enumerate([0.1, 1.0])]
    assert follow({"topic": "/speed", "in": [1, 0.1]}, doubles, data).tolist() == [True, True]


@pytest.mark.parametrize("encoding", ["ros1", "cdr"])
def test_a_field_of_a_type_only_the_recording_defines(encoding: str) -> None:
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore

    own = Typestore()
    own.register(get_types_from_msg(MODE_TEXT, MODE))
    own.register({n: store(encoding).fielddefs[n] for n in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")})
    T = store(encoding).types
    extra = {"seq": 0} if encoding == "ros1" else {}
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="x", **extra)
    values = [("idle", 0.5, 3), ("dock", 0.25, -2), ("dock", 2.0, 9)]
    data = [
        (t, payload(MODE, encoding, own, name=n, level=lvl, code=c, flags=np.array([True]), header=header))
        for t, (n, lvl, c) in enumerate(values)
    ]
    # the definition text as the recording carries it (the Header after a separator, as genmsg writes it)
    header_text = store(encoding).generate_msgdef("std_msgs/msg/Header", ros_version=1 if encoding == "ros1" else 2)[0]
    text = MODE_TEXT + "=" * 80 + "\nMSG: std_msgs/Header\n" + header_text
    conn = connection("/mode", MODE, encoding, text)
    assert follow({"topic": "/mode", "field": "name", "equals": "dock"}, conn, data).tolist() == [False, True, True]
    assert follow({"topic": "/mode", "field": "level", "below": 1}, conn, data).tolist() == [True, True, False]
    assert follow({"topic": "/mode", "field": "code", "in": [3, 9]}, conn, data).tolist() == [True, False, True]
    assert follow({"topic": "/mode", "field": "header.frame_id", "equals": "x"}, conn, data).tolist() == [True] * 3


def test_nested_fields_of_a_standard_type() -> None:
    odom = "nav_msgs/msg/Odometry"
    conn = connection("/odom", odom, "cdr")
    T = ROS2_STORE.types
    data = []
    for t, speed in enumerate([0.0, 0.5, 0.05]):
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=speed, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        )
        message = T[odom](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="o"),
            child_frame_id="b",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
                covariance=np.zeros(36),
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )
        data.append((t, bytes(ROS2_STORE.serialize_cdr(message, odom))))
    when = {"topic": "/odom", "field": "twist.twist.linear.x", "above": -0.1, "below": 0.1}
    assert follow(when, conn, data).tolist() == [True, False, True]
    bare = dataclasses.replace(conn, msgdef="", schema_encoding="")  # no definition: rosbags' standard one
    assert follow(when, bare, data).tolist() == [True, False, True]


@pytest.mark.parametrize(
    ("when", "conn", "message"),
    [
        ({"topic": "/dock", "equals": "yes"}, ("std_msgs/msg/Bool", ""), "'yes' cannot equal the field, a bool"),
        ({"topic": "/dock", "equals": 1}, ("std_msgs/msg/Bool", ""), "1 cannot equal the field, a bool"),
        ({"topic": "/dock", "above": 1}, ("std_msgs/msg/String", ""), "above and below compare numbers"),
        ({"topic": "/dock", "equals": True}, ("std_msgs/msg/Int32", ""), "True cannot equal the field, a int"),
        ({"topic": "/dock", "equals": 1.5}, ("std_msgs/msg/Int32", ""), "1.5 cannot equal the field"),
        ({"topic": "/dock", "equals": 1}, ("nav_msgs/msg/Odometry", ""), "name the field to read (field: a.b)"),
        (
            {"topic": "/dock", "field": "pose.x", "equals": 1},
            ("nav_msgs/msg/Odometry", ""),
            "pose.x is not a field of geometry_msgs/msg/PoseWithCovariance (it has pose, covariance)",
        ),
        (
            {"topic": "/dock", "field": "pose", "equals": 1},
            ("nav_msgs/msg/Odometry", ""),
            "pose of nav_msgs/msg/Odometry is a message",
        ),
        ({"topic": "/dock", "field": "pose.covariance", "equals": 1}, ("nav_msgs/msg/Odometry", ""), "is an array"),
        ({"topic": "/dock", "field": "data", "equals": 1}, ("my_msgs/msg/Unknown", ""), "has no definition"),
        ({"topic": "/dock", "field": "data", "equals": 1}, ("my_msgs/msg/Bad", "this is not a msg"), "does not parse"),
    ],
)
def test_what_cannot_hold_is_refused_once_per_connection(when: dict, conn: tuple, message: str) -> None:
    msgtype, text = conn
    if text or msgtype.startswith("my_msgs"):
        made = Connection(1, "/dock", msgtype, "cdr", text, "ros2msg")
    else:
        made = connection("/dock", msgtype, "cdr")
    with pytest.raises(ScanbatchError) as caught:
        Followed([chain_with(when)]).watch(made)
    assert message in str(caught.value)
    assert str(caught.value).startswith("chain.yaml:")
    assert caught.value.exit_code == EXIT_USAGE


def test_a_condition_topic_not_in_the_recording_is_an_error() -> None:
    followed = Followed([chain_with({"topic": "/docking/activ", "equals": True})])
    seen = {"/docking/active": connection("/docking/active", "std_msgs/msg/Bool", "cdr"), "/scan": None}
    with pytest.raises(
        ScanbatchError, match=r"topic /docking/activ is not in the recording; did you mean /docking/active\?"
    ):
        followed.check(seen)


def test_other_topics_and_encodings_are_not_followed() -> None:
    followed = Followed([chain_with({"topic": "/dock", "equals": True})])
    assert not followed.watch(connection("/other", "std_msgs/msg/Bool", "cdr"))
    assert followed.topics == {"/dock"}
    with pytest.raises(ScanbatchError, match="scanbatch reads ros1 and cdr messages"):
        followed.watch(Connection(3, "/dock", "std_msgs/msg/Bool", "json", "", ""))


def test_a_message_that_does_not_decode_is_noted_and_skipped() -> None:
    conn = connection("/dock", "std_msgs/msg/Bool", "cdr")
    chain = chain_with({"topic": "/dock", "equals": True})
    followed = Followed([chain])
    followed.watch(conn)
    followed.add(RawMessage(conn, 1, 1, payload("std_msgs/msg/Bool", "cdr", data=True)))
    followed.add(RawMessage(conn, 2, 2, b"\x00"))
    timeline = followed.timelines[chain.conditions()[0]]
    assert timeline.at(np.array([3], np.int64)).tolist() == [True]
    assert followed.notes({"/dock": conn}) == [
        "/dock: 1 messages did not decode as their definition; the condition kept its value before them"
    ]


def test_late_messages_are_counted() -> None:
    conn = connection("/dock", "std_msgs/msg/Bool", "cdr")
    followed = Followed([chain_with({"topic": "/dock", "equals": True})])
    followed.watch(conn)
    followed.evaluated_ns = 10
    followed.add(RawMessage(conn, 5, 5, payload("std_msgs/msg/Bool", "cdr", data=True)))
    followed.add(RawMessage(conn, 11, 11, payload("std_msgs/msg/Bool", "cdr", data=True)))
    assert followed.late == {"/dock": 1}
    assert "not in log-time order" in followed.notes({})[0]


def test_two_filters_on_one_topic_share_nothing_but_the_messages() -> None:
    entries = [
        {"name": "a", "type": "laser_filters/LaserScanRangeFilter", "when": {"topic": "/n", "above": 1}},
        {"name": "b", "type": "laser_filters/LaserScanRangeFilter", "when": {"topic": "/n", "below": 1}},
        {"name": "c", "type": "laser_filters/LaserScanRangeFilter", "when": {"topic": "/n", "above": 1}},
    ]
    chain = FilterChain(parse_chain(yaml.safe_dump({"scan_filter_chain": entries}), "chain.yaml"))
    assert len(chain.conditions()) == 2  # a and c test the same thing: one timeline
    conn = connection("/n", "std_msgs/msg/Float64", "ros1")
    followed = Followed([chain])
    followed.watch(conn)
    for t, v in enumerate([0.0, 2.0]):
        followed.add(RawMessage(conn, t, t, payload("std_msgs/msg/Float64", "ros1", data=v)))
    a, b = (followed.timelines[c].at(np.array([0, 1], np.int64)).tolist() for c in chain.conditions())
    assert (a, b) == ([False, True], [True, False])
