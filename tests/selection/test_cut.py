"""A run's choice of what its output holds: routes per connection, where messages lie, plans per chunk, summary."""

from __future__ import annotations

import pytest
from recordings import ROS1_STORE, SCAN

from scanbatch.convert import Converter, UnconvertibleError
from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, RawMessage
from scanbatch.latching import LATCHED_QOS
from scanbatch.selection import TimeRange, TopicSelection
from scanbatch.selection.cut import ChunkPlan, Cut, Where

S = 10**9
T0 = 1_700_000_000 * S


def _ros1(cid: int, topic: str, msgtype: str = "std_msgs/msg/String", latching: str = "0") -> Connection:
    text, md5 = ROS1_STORE.generate_msgdef(msgtype, ros_version=1)
    return Connection(cid, topic, msgtype.replace("/msg/", "/"), "ros1", text, "ros1msg", md5, {"latching": latching})


SCANS, TF, STATIC, MAP, CAMERA = (
    _ros1(1, "/scan", SCAN),
    _ros1(2, "/tf", "tf2_msgs/msg/TFMessage"),
    _ros1(3, "/tf_static", "tf2_msgs/msg/TFMessage", "1"),
    _ros1(4, "/map", latching="1"),
    _ros1(5, "/camera/info"),
)
ALL = (SCANS, TF, STATIC, MAP, CAMERA)


def _cut(start=None, end=None, **kwargs) -> Cut:
    cut = Cut(TimeRange.parse(start, end), **kwargs)
    for c in ALL:
        cut.route(c)
    return cut


def _message(connection: Connection, seconds: float) -> RawMessage:
    return RawMessage(connection, T0 + int(seconds * S), T0, b"x")


def test_no_choice_copies_everything_whole():
    cut = Cut()
    routes = [cut.route(c) for c in ALL]
    assert all(r.copied and r.convert is None and r.like is c for r, c in zip(routes, ALL))
    cut.begin(T0, T0 + 100 * S)
    assert cut.where(T0 + 50 * S) is Where.IN
    assert cut.chunk_plan(T0, T0 + 100 * S, frozenset({1, 2, 5}), frozenset({2})) == (
        ChunkPlan.COPY,
        frozenset({1, 2, 5}),
    )
    summary = cut.finish()
    assert summary.left_out == {} and summary.outside_range == 0 and summary.start_ns is None


def test_where_and_the_tf_window():
    cut = _cut("20", "30")
    cut.begin(T0, T0 + 100 * S)
    assert [cut.where(T0 + t * S) for t in (19.999, 20, 29.999, 30)] == [
        Where.BEFORE,
        Where.IN,
        Where.IN,
        Where.AFTER,
    ]
    assert [cut.feeds_tf(T0 + t * S) for t in (9.9, 10, 30.9, 31)] == [False, True, True, False]


def test_chunks_inside_outside_and_at_the_edges():
    cut = _cut("20", "30", topics=TopicSelection.parse(exclude=["/camera/.*"]))
    cut.begin(T0, T0 + 100 * S)
    tf = frozenset({2})
    plan = lambda a, b, ids: cut.chunk_plan(T0 + a * S, T0 + b * S, frozenset(ids), tf)  # noqa: E731
    assert plan(21, 29, {1, 2}) == (ChunkPlan.COPY, frozenset({1, 2}))
    assert plan(21, 29, {1, 5}) == (ChunkPlan.READ, frozenset({1, 5}))  # an excluded topic inside: rewritten
    assert plan(19, 21, {1, 2}) == (ChunkPlan.READ, frozenset({1, 2}))  # the edge
    assert plan(0, 5, {1, 2, 5}) == (ChunkPlan.SKIP, frozenset())  # before the tf window
    assert plan(0, 5, {1, 3, 4, 5}) == (ChunkPlan.READ, frozenset({3, 4}))  # static and latched kept
    assert plan(5, 15, {1, 2}) == (ChunkPlan.READ, frozenset({2}))  # transforms for the first scans
    assert plan(30, 30.5, {1, 2}) == (ChunkPlan.READ, frozenset({2}))  # transforms the last scans wait for
    assert plan(31, 40, {1, 2, 3}) == (ChunkPlan.SKIP, frozenset())


def test_before_start_keeps_static_and_the_last_latched_and_counts_the_rest():
    cut = _cut("20", topics=TopicSelection.parse(exclude=["/camera/.*"]))
    cut.begin(T0, T0 + 100 * S)
    written = []
    for connection, t in [(STATIC, 0), (MAP, 1), (MAP, 2), (SCANS, 3), (CAMERA, 4), (STATIC, 5)]:
        message = _message(connection, t)
        assert cut.where(message.log_time) is Where.BEFORE
        if (now := cut.keep_before_start(message)) is not None:
            written.append((now.connection.topic, t))
    assert written == [("/tf_static", 0), ("/tf_static", 5)]
    assert [(m.connection.topic, m.log_time) for m in cut.release()] == [("/map", T0 + 2 * S)]
    assert cut.release() == []
    cut.where(T0 + 21 * S)
    summary = cut.finish()
    assert summary.kept_before_start == 3
    assert summary.outside_range == 2  # the first /map and the scan
    assert summary.left_out == {"/camera/info": {"why": "matched by --exclude-topic-regex", "messages": 1}}
    assert summary.start_ns == T0 + 20 * S and summary.end_ns is None


def test_include_names_what_was_not_matched_and_patterns_matching_nothing():
    cut = _cut(topics=TopicSelection.parse(include=["/scan", "/tf.*", "/nothing"]))
    assert not cut.routes[5].copied and cut.routes[1].copied
    cut.where(T0)
    cut.leave_out(_message(CAMERA, 1))
    cut.skipped({5: 10, 1: 3})
    summary = cut.finish()
    assert summary.left_out == {
        "/camera/info": {"why": "not matched by --include-topic-regex", "messages": 11},
        "/map": {"why": "not matched by --include-topic-regex", "messages": 0},
    }
    assert summary.outside_range == 3
    assert summary.notes == ["--include-topic-regex '/nothing' matches no topic of the recording"]


def test_conversion_routes_and_payloads():
    cut = Cut(converter=Converter("cdr", "rosbag2"))
    route = cut.route(STATIC)
    assert route.copied and route.convert is not None
    assert route.like.metadata == {"offered_qos_profiles": LATCHED_QOS} and route.like.encoding == "cdr"
    assert not cut.copied_as_is({3})
    message = RawMessage(STATIC, T0, T0, bytes(ROS1_STORE.serialize_ros1(_tf_message(), "tf2_msgs/msg/TFMessage")))
    assert cut.payload(message)[:4] == b"\x00\x01\x00\x00"
    assert cut.payload(message._replace(data=b"\x01")) is None
    assert cut.losses() == [("/tf_static", 1)]
    summary = cut.finish()
    assert summary.converted_to == "cdr" and summary.notes[0].startswith("ROS1 -> ROS 2: header.seq and callerid")


def _tf_message():
    T = ROS1_STORE.types
    return T["tf2_msgs/msg/TFMessage"](transforms=[])


def test_unconvertible_topics_refuse_the_run_in_one_line_or_are_left_out():
    bad = Connection(9, "/w", "x_msgs/msg/W", "cdr", "wstring w", "ros2msg")
    json = Connection(10, "/j", "x", "json", "", "")
    cut = Cut(converter=Converter("ros1", "rosbag1"))
    for c in (bad, json):
        assert not cut.route(c).copied
    with pytest.raises(UnconvertibleError) as err:
        cut.check()
    assert str(err.value).startswith("cannot convert to ROS1 messages: /w (x_msgs/msg/W: rosbags cannot build its")
    assert "; /j (x: json messages, which a ROS bag cannot hold); leave them out with --skip-unconvertible" in str(
        err.value
    )
    lenient = Cut(converter=Converter("ros1", "rosbag1"), skip_unconvertible=True)
    for c in (bad, json):
        lenient.route(c)
    lenient.check()
    assert lenient.finish().left_out["/j"]["why"] == (
        "cannot be converted: json messages, which a ROS bag cannot hold (--skip-unconvertible)"
    )


def test_an_excluded_topic_that_cannot_be_converted_does_not_refuse_the_run():
    cut = Cut(None, TopicSelection.parse(exclude=["/j"]), converter=Converter("ros1", "rosbag1"))
    cut.route(Connection(10, "/j", "x", "json", "", ""))
    cut.check()


def test_a_stream_resolves_the_range_at_its_first_message_and_refuses_an_empty_one_at_the_end():
    cut = _cut("500")
    cut.begin(None, None)
    assert cut.where(T0 + 3 * S) is Where.BEFORE  # 500 s after this first message
    cut.where(T0 + 100 * S)
    with pytest.raises(ScanbatchError, match=r"^--start 500 \(.*\) is after the recording's last message"):
        cut.finish()


def test_a_range_in_a_gap_of_the_recording_is_refused():
    cut = _cut("20", "30")
    cut.begin(T0, T0 + 100 * S)
    cut.where(T0 + 10 * S)
    cut.where(T0 + 40 * S)
    with pytest.raises(
        ScanbatchError,
        match=r"^--start 20 --end 30: the recording has no message from 20\.000 s after the first message, ",
    ):
        cut.finish()


def test_an_indexed_recording_is_refused_before_any_work():
    with pytest.raises(ScanbatchError, match="is not after the recording's first message"):
        _cut(None, "1600000000").begin(T0, T0 + 100 * S)
