"""Recorded parameter changes as reconfigure calls: ROS1 dynamic_reconfigure Config (start-up burst, latched
message, whole configs and what changed) and ROS 2 ParameterEvent (new and changed parameters of the node)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from recordings import ROS1_STORE, ROS2_STORE

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.chain.follow import Followed
from scanbatch.chain.replay import BURST_NS, Replay, replay_node
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Connection, RawMessage
from scanbatch.scan import NS, ScanBatch

NODE = "/scan_to_scan_filter_chain"
BOX = {
    "box_frame": "base_link",
    "min_x": -1.0,
    "max_x": 1.0,
    "min_y": -1.0,
    "max_y": 1.0,
    "min_z": -1.0,
    "max_z": 1.0,
    "invert": False,
}
CHAIN = [
    {"name": "box", "type": "laser_filters/LaserScanBoxFilter", "params": BOX},
    {
        "name": "cut",
        "type": "laser_filters/LaserScanRangeFilter",
        "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0},
    },
    {
        "name": "bounds",
        "type": "laser_filters/LaserScanAngularBoundsFilter",
        "params": {"lower_angle": -1.0, "upper_angle": 1.0},
    },
]


def config(flavour: str = "ros1"):
    text = yaml.safe_dump({"scan_filter_chain": CHAIN})
    return parse_chain(text, "chain.yaml", flavour)


def config_message(values: dict) -> bytes:
    """A dynamic_reconfigure/Config as a server publishes it: each parameter in the array of its type."""
    T = ROS1_STORE.types
    parts = {"bools": [], "ints": [], "strs": [], "doubles": []}
    for name, value in values.items():
        if isinstance(value, bool):
            parts["bools"].append(T["dynamic_reconfigure/msg/BoolParameter"](name=name, value=value))
        elif isinstance(value, int):
            parts["ints"].append(T["dynamic_reconfigure/msg/IntParameter"](name=name, value=value))
        elif isinstance(value, str):
            parts["strs"].append(T["dynamic_reconfigure/msg/StrParameter"](name=name, value=value))
        else:
            parts["doubles"].append(T["dynamic_reconfigure/msg/DoubleParameter"](name=name, value=value))
    group = T["dynamic_reconfigure/msg/GroupState"](name="Default", state=True, id=0, parent=0)
    message = T["dynamic_reconfigure/msg/Config"](**parts, groups=[group])
    return bytes(ROS1_STORE.serialize_ros1(message, "dynamic_reconfigure/msg/Config"))


def event_message(node: str, new: dict | None = None, changed: dict | None = None) -> bytes:
    T = ROS2_STORE.types
    kinds = {bool: (1, "bool_value"), int: (2, "integer_value"), float: (3, "double_value"), str: (4, "string_value")}

    def parameter(name, value):
        kind, slot = kinds[type(value)]
        return T["rcl_interfaces/msg/Parameter"](
            name=name,
            value=T["rcl_interfaces/msg/ParameterValue"](
                type=kind,
                **{"bool_value": False, "integer_value": 0, "double_value": 0.0, "string_value": "", slot: value},
                byte_array_value=np.zeros(0, np.uint8),
                bool_array_value=np.zeros(0, bool),
                integer_array_value=np.zeros(0, np.int64),
                double_array_value=np.zeros(0, np.float64),
                string_array_value=[],
            ),
        )

    message = T["rcl_interfaces/msg/ParameterEvent"](
        stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        node=node,
        new_parameters=[parameter(k, v) for k, v in (new or {}).items()],
        changed_parameters=[parameter(k, v) for k, v in (changed or {}).items()],
        deleted_parameters=[],
    )
    return bytes(ROS2_STORE.serialize_cdr(message, "rcl_interfaces/msg/ParameterEvent"))


def ros1_connection(topic: str, cid: int) -> Connection:
    text, md5 = ROS1_STORE.generate_msgdef("dynamic_reconfigure/msg/Config")
    return Connection(cid, topic, "dynamic_reconfigure/Config", "ros1", text, "ros1msg", md5, {"latching": "1"})


EVENTS = Connection(9, "/parameter_events", "rcl_interfaces/msg/ParameterEvent", "cdr", "", "ros2msg")


def replayed(messages: list[tuple[Connection, int, bytes]], flavour: str = "ros1", node: str = NODE):
    cfg = config(flavour)
    replay = Replay([(node, cfg)])
    followed = Followed([], replay)
    watched = set()
    for conn, _, _ in messages:
        if conn.id not in watched and followed.watch(conn):
            watched.add(conn.id)
    for conn, time, data in messages:
        followed.add(RawMessage(conn, time, time, data))
    chain = FilterChain(cfg)
    chain.follow(0, queues=replay.queues_for(node, cfg))
    return chain, replay, followed


def test_ros1_start_up_burst_is_no_change_and_later_configs_are() -> None:
    topic = ros1_connection(f"{NODE}/box/parameter_updates", 1)
    defaults = BOX
    burst = [
        (topic, 100, config_message(defaults)),
        (topic, 101, config_message(defaults)),
        (topic, 102, config_message(BOX)),
    ]
    later = [
        (topic, 5 * NS, config_message({**BOX, "min_x": -0.5})),
        (topic, 6 * NS, config_message({**BOX, "min_x": -0.5, "box_frame": "odom", "invert": True})),
    ]
    chain, replay, followed = replayed(burst + later)
    queue = replay.queues_for(NODE, chain.config)["box"]
    assert queue.startup == BOX and queue.startup_ns == 100
    assert [dict(c.changed) for c in queue.calls] == [{"min_x": -0.5}, {"box_frame": "odom", "invert": True}]
    assert dict(queue.calls[1].values) == {**BOX, "min_x": -0.5, "box_frame": "odom", "invert": True}  # all of it
    chain.activity.finish()
    box = chain.filters[0]
    assert (box.params.min_x, box.params.box_frame, box.params.invert) == (-0.5, "odom", True)
    assert box.tf_frames() == ("odom",)
    assert [(c.time_ns, c.parameter, c.value) for c in chain.stats[0].parameter_changes] == [
        (5 * NS, "min_x", -0.5),
        (6 * NS, "invert", True),  # in the message's order: bools, ints, strs, doubles
        (6 * NS, "box_frame", "odom"),
    ]
    assert chain.activity.startup_notes() == []
    assert followed.notes({topic.topic: topic}) == []


def test_a_start_up_config_unlike_the_chain_file_is_said_and_not_applied() -> None:
    topic = ros1_connection(f"{NODE}/cut/parameter_updates", 2)
    robot = {
        "lower_threshold": 0.25,
        "upper_threshold": 100000.0,
        "use_message_range_limits": False,
        "lower_replacement_value": -1.0,
        "upper_replacement_value": 100000.0,
    }
    chain, _replay, _ = replayed([(topic, 3 * NS, config_message(robot))])  # a latched message: a later recording
    assert chain.filters[1].params.lower_threshold == 0.5
    notes = chain.activity.startup_notes()
    assert notes == [
        "--replay-params: cut: the start-up config recorded at 3.000 s differs from the chain file: lower_threshold "
        "0.25 (the chain file: 0.5); the chain file's values hold until a recorded change"
    ]
    later = [
        (topic, 3 * NS, config_message(robot)),
        (topic, 3 * NS + BURST_NS + 1, config_message({**robot, "lower_threshold": 0.3})),
    ]
    chain, _, _ = replayed(later)
    chain.activity.finish()
    assert chain.filters[1].params.lower_threshold == 0.3  # what changed: against the message before, not the file
    assert [(c.parameter, c.value) for c in chain.stats[1].parameter_changes] == [("lower_threshold", 0.3)]


def test_ros1_changes_apply_from_their_log_time_on() -> None:
    topic = ros1_connection(f"{NODE}/cut/parameter_updates", 2)
    base = {
        "lower_threshold": 0.5,
        "upper_threshold": 100000.0,
        "use_message_range_limits": False,
        "lower_replacement_value": -1.0,
        "upper_replacement_value": 100000.0,
    }
    cut = parse_chain(yaml.safe_dump({"scan_filter_chain": CHAIN[1:2]}), "chain.yaml")
    replay = Replay([(NODE, cut)])
    followed = Followed([], replay)
    assert followed.watch(topic)
    for time, values in ((0, base), (2 * NS, {**base, "lower_threshold": 1.5})):
        followed.add(RawMessage(topic, time, time, config_message(values)))
    chain = FilterChain(cut)
    chain.follow(0, queues=replay.queues_for(NODE, cut))
    batch = ScanBatch.empty(4, 3, 0)
    batch.ranges[:] = 1.0
    times = np.array([NS, 2 * NS - 1, 2 * NS, 3 * NS], np.int64)
    out = chain.update(batch, FilterContext(), times)
    assert out.ranges[:, 0].tolist() == [1.0, 1.0, -1.0, -1.0]


def test_ros2_parameter_events_of_the_node() -> None:
    start = event_message(
        NODE, new={"filter2.params.lower_threshold": 0.5, "filter2.name": "cut", "use_sim_time": False}
    )
    change = event_message(
        "scan_to_scan_filter_chain", changed={"filter2.params.lower_threshold": 0.9, "filter2.params.disp_histogram": 0}
    )
    other = event_message("/another_node", changed={"filter2.params.lower_threshold": 7.0})
    beyond = event_message(NODE, changed={"filter9.params.x": 1.0})
    messages = [(EVENTS, 1, start), (EVENTS, 2 * NS, change), (EVENTS, 3 * NS, other), (EVENTS, 4 * NS, beyond)]
    chain, replay, followed = replayed(messages, "ros2")
    queue = replay.queues_for(NODE, chain.config)["cut"]
    assert queue.startup == {"lower_threshold": 0.5}
    assert [dict(c.values) for c in queue.calls] == [{"lower_threshold": 0.9, "disp_histogram": 0}]
    chain.activity.finish()
    assert chain.filters[1].params.lower_threshold == 0.9
    listed = {c.parameter: (c.applied, c.why) for c in chain.stats[1].parameter_changes}
    assert listed == {
        "lower_threshold": (True, ""),
        "disp_histogram": (False, "the ros2 LaserScanRangeFilter has no parameter disp_histogram"),
    }
    assert chain.activity.startup_notes() == []
    assert followed.notes({"/parameter_events": EVENTS}) == [
        "/parameter_events: /scan_to_scan_filter_chain sets filter9.params.x, but its chain has 3 filters"
    ]


def test_a_change_for_a_filter_without_a_cfg_is_reported_not_applied() -> None:
    change = event_message(NODE, changed={"filter3.params.lower_angle": 0.5})
    chain, _, _ = replayed([(EVENTS, NS, change)], "ros2")
    chain.activity.finish()
    (listed,) = chain.stats[2].parameter_changes
    assert (listed.parameter, listed.applied) == ("lower_angle", False)
    assert chain.filters[2].params.lower_angle == -1.0


def test_nothing_to_replay_is_said_with_what_the_recording_has() -> None:
    other = ros1_connection("/laser_filter/box/parameter_updates", 3)
    cfg = config()
    replay = Replay([(NODE, cfg)])
    followed = Followed([], replay)
    assert not followed.watch(other)
    (note,) = followed.notes({other.topic: other})
    assert note == (
        "--replay-params: the recording holds no parameter changes of /scan_to_scan_filter_chain; it has "
        "/laser_filter/box/parameter_updates (give --node)"
    )
    (note,) = Followed([], Replay([(NODE, cfg)])).notes({})
    assert "no */parameter_updates topic and no /parameter_events" in note


def test_the_node_whose_changes_are_replayed() -> None:
    plain = config()
    assert replay_node(plain, None) == NODE
    assert replay_node(plain, "robot1/laser_filter") == "/robot1/laser_filter"
    text = yaml.safe_dump({"robot1": {"laser_filter": {"scan_filter_chain": CHAIN}}})
    assert replay_node(parse_chain(text, "chain.yaml", node="laser_filter"), "laser_filter") == "/robot1/laser_filter"
    wildcard = yaml.safe_dump({"/**": {"ros__parameters": {"filter1": CHAIN[1]}}})
    assert replay_node(parse_chain(wildcard, "chain.yaml"), None) == NODE


def test_two_chains_for_one_node_must_agree() -> None:
    other = parse_chain(yaml.safe_dump({"scan_filter_chain": CHAIN[:1]}), "other.yaml")
    with pytest.raises(ScanbatchError, match="two chains take the changes of node"):
        Replay([(NODE, config()), (NODE, other)])
    Replay([(NODE, config()), (NODE, config())])  # the same chain for two topics: fine
