"""What is kept from before --start: every static transform, the last message of each latched connection."""

from __future__ import annotations

from scanbatch.io import Connection, RawMessage
from scanbatch.latching import LATCHED_QOS, is_latched, qos_is_latched
from scanbatch.selection import BeforeStart

V8_LATCHED = (  # rosbag2's own metadata version 4 text (rosbag2_py talker test bag), integer enums
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 0\n    nsec: 0\n"
    "  lifespan:\n    sec: 10\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false"
)
V9_VOLATILE = "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"


def _connection(cid: int, topic: str, encoding: str = "ros1", **metadata: str) -> Connection:
    return Connection(cid, topic, "std_msgs/String", encoding, "", "", metadata=metadata)


def _message(connection: Connection, t: int) -> RawMessage:
    return RawMessage(connection, t, t, b"%d" % t)


def test_latching_as_each_family_records_it():
    assert is_latched(_connection(1, "/map", latching="1"))
    assert is_latched(_connection(1, "/map", latching="true"))  # MCAP's ros1 profile
    assert not is_latched(_connection(1, "/map", latching="0"))
    assert not is_latched(_connection(1, "/map"))
    assert is_latched(_connection(1, "/map", "cdr", offered_qos_profiles=V8_LATCHED))
    assert is_latched(_connection(1, "/map", "cdr", offered_qos_profiles=LATCHED_QOS))
    assert not is_latched(_connection(1, "/map", "cdr", offered_qos_profiles=V9_VOLATILE))
    assert not is_latched(_connection(1, "/map", "cdr", offered_qos_profiles="[]"))
    assert qos_is_latched(V9_VOLATILE + "- durability: transient_local\n")  # any of several publishers


def test_qos_text_that_does_not_parse_is_not_latched():
    assert not qos_is_latched("- a: [unclosed")
    assert not qos_is_latched("&a [*a, *a]")
    assert not qos_is_latched("just text")


def test_static_transforms_are_all_kept_and_latched_ones_last_per_connection():
    static = _connection(1, "/tf_static", latching="1")
    map_a = _connection(2, "/map", latching="1", callerid="/a")
    map_b = _connection(3, "/map", latching="1", callerid="/b")
    plain = _connection(4, "/chatter", latching="0")
    before = BeforeStart({"/tf_static"})
    for c in (static, map_a, map_b, plain):
        before.watch(c)
    assert before.connection_ids == {1, 2, 3}
    now = [before.take(_message(c, t)) for c, t in [(static, 1), (map_a, 2), (map_b, 3), (map_a, 5), (static, 6)]]
    assert [m.log_time if m else None for m in now] == [1, None, None, None, 6]
    assert before.take(_message(plain, 7)) is None
    released = before.release()
    assert [(m.connection.id, m.log_time) for m in released] == [(3, 3), (2, 5)]  # in log-time order
    assert before.kept == 4 and before.passed == 1 and before.release() == []
