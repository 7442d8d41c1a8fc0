"""Filters that switch on and off, end to end: windows, conditions on a topic and recorded parameter changes
through ``scanbatch filter``, on every recording family, against an independent computation of which scans
each filter saw (read back with rosbags or mcap, and the C++ temporal filters' transcription)."""

from __future__ import annotations

import json
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from parity import output_scans
from recordings import FORMATS, ROS1_STORE, ROS2_STORE, Scan, encoding_of, output_name, serialize, write_recording
from temporal_oracle import ArrayFilter

import scanbatch
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext
from scanbatch.filters.registry import build_filter
from scanbatch.scan import NS, ScanBatch
from scanbatch.tf.buffer import TransformBuffer
from scanbatch.tf.messages import TransformRecord

N = 64
FIRST = 1_000 * NS  # the recording's first message (/tf_static, then the first /dock message)
SCAN_AT = [FIRST + 50_000_000 + k * 100_000_000 for k in range(N)]  # 10 Hz from 0.05 s
DOCK = [
    (0, False),
    (1_050_000_000, True),
    (2_222_000_000, False),
    (3_150_000_000, True),
    (3_150_000_000, False),
    (3_150_000_000, True),
    (5_000_000_001, False),
]  # (ns after the first message, value): ties at a scan
BOX = {"box_frame": "base_link", "min_x": 0.6, "max_x": 1.4, "min_y": -0.5, "max_y": 0.5, "min_z": -1.0, "max_z": 1.0}
CHAIN = [
    {
        "name": "cut",
        "type": "laser_filters/LaserScanRangeFilter",
        "when": {"topic": "/dock", "equals": True},
        "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0},
    },
    {
        "name": "median",
        "type": "laser_filters/LaserArrayFilter",
        "active": ["0.75:2.45", "4.05:"],
        "params": {
            "range_filter_chain": [
                {"name": "m", "type": "filters/MultiChannelMedianFilterFloat", "params": {"number_of_observations": 3}}
            ]
        },
    },
    {"name": "box", "type": "laser_filters/LaserScanBoxFilter", "active": [{"from": 1.45, "to": 3.35}], "params": BOX},
]
STATIC = [
    {
        "parent": "base_link",
        "child": "laser",
        "static": True,
        "stamp_sec": 0,
        "stamp_nsec": 0,
        "x": 0.2,
        "y": 0.0,
        "z": 0.3,
        "qx": 0.0,
        "qy": 0.0,
        "qz": 0.0,
        "qw": 1.0,
    }
]


def make_scans(seed: int = 5) -> list[Scan]:
    rng = np.random.default_rng(seed)
    scans = []
    for k, t in enumerate(SCAN_AT):
        ranges = rng.uniform(0.1, 2.0, 24).astype(np.float32)
        ranges[rng.random(24) < 0.05] = np.nan
        scans.append(
            Scan(
                ranges=ranges.tolist(),
                angle_min=-0.6,
                angle_increment=0.05,
                angle_max=0.55,
                sec=t // NS,
                nsec=t % NS,
                seq=k,
            )
        )
    return scans


def dock_messages(encoding: str, dock=DOCK, topic: str = "/dock") -> list:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    return [(topic, "std_msgs/msg/Bool", FIRST + t, store.types["std_msgs/msg/Bool"](data=v)) for t, v in dock]


def write_chain(tmp_path: Path, entries: list[dict], name: str = "chain.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"scan_filter_chain": entries}, sort_keys=False))
    return path


def inside(windows: list[tuple[float, float | None]], t: int) -> bool:
    """Plain: log time t inside a window [from, to) of seconds after the first message."""
    at = lambda s: FIRST + int(Decimal(str(s)) * NS)  # noqa: E731
    return any(at(lo) <= t and (hi is None or t < at(hi)) for lo, hi in windows)


def latest(dock, t: int) -> bool:
    value = False
    for when, v in dock:
        if FIRST + when <= t:
            value = v
    return value


def expected_ranges(
    scans: list[Scan], dock=DOCK, median_windows=((0.75, 2.45), (4.05, None)), box_windows=((1.45, 3.35),)
) -> tuple[list[np.ndarray], dict[str, int]]:
    """Scan by scan: which filters are on (computed here, plainly), and what they make of it."""
    median = ArrayFilter([("MultiChannelMedianFilterFloat", 3)], None)  # sees the scans of its windows only
    box = build_filter(parse_chain(yaml.safe_dump({"scan_filter_chain": [CHAIN[2]]}), "x").filters[0], "ros1")
    buffer = TransformBuffer()
    buffer.set_transform(TransformRecord("base_link", "laser", 0, (0.2, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)), static=True)
    out, seen = [], {"cut": 0, "median": 0, "box": 0}
    for scan, t in zip(scans, SCAN_AT, strict=True):
        ranges = np.array(scan.ranges, np.float32)
        if latest(dock, t):
            ranges = np.where(ranges <= np.float32(0.5), np.float32(-1.0), ranges)
            seen["cut"] += 1
        if inside(median_windows, t):
            ranges = np.array(median.update(ranges.tolist(), [])[0], np.float32)
            seen["median"] += 1
        if inside(box_windows, t):
            one = ScanBatch.empty(1, len(ranges), 0)
            one.ranges[0] = ranges
            one.angle_min[:], one.angle_increment[:], one.angle_max[:] = -0.6, 0.05, 0.55
            one.range_min[:], one.range_max[:], one.scan_time[:] = 0.05, 10.0, 0.1
            one.stamp_sec[:], one.stamp_nsec[:], one.frame_id[:] = t // NS, t % NS, "laser"
            ranges = box.update(one, FilterContext(tf=buffer)).ranges[0]
            seen["box"] += 1
        out.append(ranges)
    return out, seen


def run_filter(run_cli, source: Path, output: Path, chain: Path, *more: str):
    result = run_cli("filter", source, output, "--chain", chain, "--json", *more)
    return result, (json.loads(result.stdout) if result.stdout.strip() else None)


def bits(values) -> list[int]:
    return np.asarray(values, np.float32).view(np.uint32).tolist()


@pytest.mark.parametrize(("family", "detail"), FORMATS)
def test_windows_and_a_condition_on_every_family_for_every_batch_size(tmp_path, run_cli, family, detail):
    scans = make_scans()
    encoding = encoding_of(family, detail)
    source = tmp_path / output_name(family, "in")
    write_recording(
        source,
        family,
        detail,
        scans,
        log_times=SCAN_AT,
        transforms=STATIC,
        others=False,
        extra_messages=dock_messages(encoding),
        chunk_size=2000,
    )
    chain = write_chain(tmp_path, CHAIN)
    want, seen = expected_ranges(scans)
    assert 0 < seen["cut"] < N and 0 < seen["median"] < N and 0 < seen["box"] < N
    outputs = []
    for size in ("1", "7", "1000"):
        output = tmp_path / output_name(family, f"out{size}")
        result, summary = run_filter(run_cli, source, output, chain, "--batch-size", size)
        assert result.exit_code == 0, result.output
        assert summary["warnings"] == []
        filters = {f["name"]: f for f in summary["topics"][0]["filters"]}
        for name, count in seen.items():
            assert (filters[name]["scans"], filters[name]["scans_inactive"]) == (count, N - count), name
        got = output_scans(output, family, detail)
        assert [t for t, _ in got] == SCAN_AT
        for k, ((_, message), ranges) in enumerate(zip(got, want, strict=True)):
            assert bits(message.ranges) == bits(ranges), (size, k)
        outputs.append([bits(m.ranges) for _, m in got])
    assert outputs[0] == outputs[1] == outputs[2]


def _mixed_mcap(path: Path, scans: list[Scan], dock_encoding: str, chunk_size: int) -> None:
    """An MCAP of cdr scans and a /dock topic in ``dock_encoding``, chunked every ``chunk_size`` bytes."""
    messages = [("/scan", "sensor_msgs/msg/LaserScan", t, s) for t, s in zip(SCAN_AT, scans, strict=True)]
    messages += [(topic, kind, t, m) for topic, kind, t, m in dock_messages(dock_encoding)]
    messages.sort(key=lambda m: m[2])
    from recordings import _scan_message

    with path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.LZ4, chunk_size=chunk_size)
        writer.start(profile="", library="tests")
        channels = {}
        for topic, msgtype, t, message in messages:
            encoding = "cdr" if topic == "/scan" else dock_encoding
            if topic not in channels:
                store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
                version = 1 if encoding == "ros1" else 2
                text = store.generate_msgdef(msgtype, ros_version=version)[0]
                name = msgtype.replace("/msg/", "/") if encoding == "ros1" else msgtype
                schema = writer.register_schema(name, f"{'ros1' if version == 1 else 'ros2'}msg", text.encode())
                channels[topic] = writer.register_channel(topic, encoding, schema)
            if topic == "/scan":
                message = _scan_message(message, ROS2_STORE)
            writer.add_message(channels[topic], t, serialize(message, msgtype, encoding), t)
        writer.finish()


@pytest.mark.parametrize("chunk_size", [1, 1 << 20])  # every message a chunk of its own, or all in one chunk
def test_a_condition_in_another_encoding_and_in_chunks_of_its_own(tmp_path, run_cli, chunk_size):
    scans = make_scans(7)
    source = tmp_path / "mixed.mcap"
    _mixed_mcap(source, scans, "ros1", chunk_size)
    chain = write_chain(tmp_path, CHAIN[:1])
    want, seen = expected_ranges(scans, median_windows=(), box_windows=())
    for size in ("1", "7"):
        output = tmp_path / f"out{size}.mcap"
        result, summary = run_filter(run_cli, source, output, chain, "--batch-size", size)
        assert result.exit_code == 0, result.output
        assert summary["topics"][0]["filters"][0]["scans"] == seen["cut"]
        got = output_scans(output, "mcap", "cdr")
        assert [bits(m.ranges) for _, m in got] == [bits(r) for r in want]


def test_a_condition_topic_not_in_the_recording_is_one_line_exit_2(tmp_path, run_cli):
    source = tmp_path / "in.mcap"
    write_recording(source, "mcap", "cdr", make_scans(), log_times=SCAN_AT, extra_messages=dock_messages("cdr"))
    chain = write_chain(tmp_path, [{**CHAIN[0], "when": {"topic": "/docking", "equals": True}}])
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"scanbatch: error: {chain}:5: filter 'cut': when: topic /docking is not in the recording; did you mean /dock?"
    ]
    assert not (tmp_path / "out.mcap").exists()
    wrong = write_chain(tmp_path, [{**CHAIN[0], "when": {"topic": "/dock", "equals": "yes"}}], "wrong.yaml")
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", wrong)
    assert result.exit_code == 2 and "'yes' cannot equal the field, a bool" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_active_option_overrides_the_files_windows(tmp_path, run_cli):
    scans = make_scans()
    source = tmp_path / "in.mcap"
    write_recording(
        source,
        "mcap",
        "cdr",
        scans,
        log_times=SCAN_AT,
        transforms=STATIC,
        others=False,
        extra_messages=dock_messages("cdr"),
    )
    chain = write_chain(tmp_path, CHAIN)
    output = tmp_path / "out.mcap"
    result, summary = run_filter(
        run_cli,
        source,
        output,
        chain,
        "--active",
        "median=1:2",
        "--active",
        "median=3.05:",
        "--active",
        "box=0.25:0.55",
    )
    assert result.exit_code == 0, result.output
    want, seen = expected_ranges(scans, median_windows=((1, 2), (3.05, None)), box_windows=((0.25, 0.55),))
    assert [bits(m.ranges) for _, m in output_scans(output, "mcap", "cdr")] == [bits(r) for r in want]
    assert {f["name"]: f["scans"] for f in summary["topics"][0]["filters"]} == seen
    result = run_cli("filter", source, tmp_path / "o2.mcap", "--chain", chain, "--active", "medain=1:2")
    assert result.exit_code == 2 and "--active medain: no filter of that name in the chain; did you mean 'median'?" in (
        result.stderr
    )
    check = run_cli("check", chain, "--active", "box=1:2")
    assert check.exit_code == 0
    assert "    active: [1 s, 2 s)  (--active)" in check.stdout.splitlines()
    assert "    when: /dock: data == true" in check.stdout.splitlines()


def test_the_summary_says_which_scans_each_filter_saw(tmp_path, run_cli):
    source = tmp_path / "in.mcap"
    write_recording(
        source,
        "mcap",
        "cdr",
        make_scans(),
        log_times=SCAN_AT,
        transforms=STATIC,
        others=False,
        extra_messages=dock_messages("cdr"),
    )
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", write_chain(tmp_path, CHAIN))
    assert result.exit_code == 0, result.output
    _, seen = expected_ranges(make_scans())
    lines = result.stderr.splitlines()
    assert any(
        line.startswith("    cut [LaserScanRangeFilter]: changed")
        and line.endswith(f", off for {N - seen['cut']} of {N} scans")
        for line in lines
    ), lines


def config_message(values: dict):
    T = ROS1_STORE.types
    parts = {"bools": [], "ints": [], "strs": [], "doubles": []}
    for name, value in values.items():
        kind = {bool: "Bool", int: "Int", str: "Str", float: "Double"}[type(value)]
        part = {"Bool": "bools", "Int": "ints", "Str": "strs", "Double": "doubles"}[kind]
        parts[part].append(T[f"dynamic_reconfigure/msg/{kind}Parameter"](name=name, value=value))
    group = T["dynamic_reconfigure/msg/GroupState"](name="Default", state=True, id=0, parent=0)
    return T["dynamic_reconfigure/msg/Config"](**parts, groups=[group])


RANGE_CFG = {
    "lower_threshold": 0.5,
    "upper_threshold": 100000.0,
    "use_message_range_limits": False,
    "lower_replacement_value": -1.0,
    "upper_replacement_value": 100000.0,
}
CHANGES = [(2_000_000_000, 1.0), (4_000_000_000, 0.3)]  # (ns after the first message, lower_threshold)


def _replay_expected(scans: list[Scan]) -> list[np.ndarray]:
    out = []
    for scan, t in zip(scans, SCAN_AT, strict=True):
        threshold = 0.5
        for when, value in CHANGES:
            if FIRST + when <= t:
                threshold = value
        ranges = np.array(scan.ranges, np.float32)
        out.append(np.where(ranges <= np.float32(threshold), np.float32(-1.0), ranges))
    return out


@pytest.mark.parametrize("size", ["1", "7"])
def test_replay_params_from_a_ros1_bag(tmp_path, run_cli, size):
    scans = make_scans()
    topic = "/laser_filter/cut/parameter_updates"
    burst = [(topic, "dynamic_reconfigure/msg/Config", FIRST + k * 1000, config_message(RANGE_CFG)) for k in range(3)]
    changes = [
        (topic, "dynamic_reconfigure/msg/Config", FIRST + when, config_message({**RANGE_CFG, "lower_threshold": v}))
        for when, v in CHANGES
    ]
    source = tmp_path / "in.bag"
    write_recording(source, "rosbag1", "lz4", scans, log_times=SCAN_AT, others=False, extra_messages=burst + changes)
    chain = write_chain(tmp_path, [{k: v for k, v in CHAIN[0].items() if k != "when"}])
    output = tmp_path / "out.bag"
    result, summary = run_filter(
        run_cli, source, output, chain, "--replay-params", "--node", "laser_filter", "--batch-size", size
    )
    assert result.exit_code == 0, result.output
    assert summary["warnings"] == []
    got = output_scans(output, "rosbag1", "lz4")
    assert [bits(m.ranges) for _, m in got] == [bits(r) for r in _replay_expected(scans)]
    (cut,) = summary["topics"][0]["filters"]
    assert [(c["time_ns"], c["parameter"], c["value"], c["applied"]) for c in cut["parameter_changes"]] == [
        (FIRST + when, "lower_threshold", value, True) for when, value in CHANGES
    ]
    text = run_cli("filter", source, tmp_path / "o.bag", "--chain", chain, "--replay-params", "--node", "laser_filter")
    assert "      2.000 s: lower_threshold = 1.0" in text.stderr.splitlines()
    plain = run_cli("filter", source, tmp_path / "p.bag", "--chain", chain, "--replay-params")  # the default node
    assert plain.exit_code == 0
    assert (
        "scanbatch: warning: --replay-params: the recording holds no parameter changes of "
        "/scan_to_scan_filter_chain; it has /laser_filter/cut/parameter_updates (give --node)"
    ) in plain.stderr


def test_the_python_api_replays_recorded_changes_as_the_command_line_does(tmp_path):
    """filter_recording(replay_params=True, node=...) and Chain.follow(recording, replay_params=True) on the ROS1 bag
    of the test above: each change from its log time on."""
    scans = make_scans()
    topic = "/laser_filter/cut/parameter_updates"
    changes = [(topic, "dynamic_reconfigure/msg/Config", FIRST + k * 1000, config_message(RANGE_CFG)) for k in range(3)]
    changes += [
        (topic, "dynamic_reconfigure/msg/Config", FIRST + when, config_message({**RANGE_CFG, "lower_threshold": v}))
        for when, v in CHANGES
    ]
    source = tmp_path / "in.bag"
    write_recording(source, "rosbag1", "lz4", scans, log_times=SCAN_AT, others=False, extra_messages=changes)
    chain = write_chain(tmp_path, [{k: v for k, v in CHAIN[0].items() if k != "when"}])
    output = tmp_path / "out.bag"
    summary = scanbatch.filter_recording(source, output, chain, replay_params=True, node="laser_filter", batch_size=5)
    want = [bits(r) for r in _replay_expected(scans)]
    assert [bits(m.ranges) for _, m in output_scans(output, "rosbag1", "lz4")] == want
    (cut,) = summary.topics[0].filters
    assert [(c.time_ns, c.value, c.applied) for c in cut.parameter_changes] == [
        (FIRST + when, value, True) for when, value in CHANGES
    ]
    alone = scanbatch.load_chain(chain)
    with scanbatch.open(source) as recording:
        assert alone.follow(recording, replay_params=True, node="laser_filter") == []
        got = [bits(r) for batch in recording.scans(batch_size=5) for r in alone.apply(batch).batch.ranges]
    assert got == want
    assert [c.value for c in alone.stats[0].parameter_changes] == [1.0, 0.3]


def parameter_event(node: str, changed: dict, new: bool = False):
    T = ROS2_STORE.types
    parameters = []
    for name, value in changed.items():
        parameters.append(
            T["rcl_interfaces/msg/Parameter"](
                name=name,
                value=T["rcl_interfaces/msg/ParameterValue"](
                    type=3,
                    bool_value=False,
                    integer_value=0,
                    double_value=value,
                    string_value="",
                    byte_array_value=np.zeros(0, np.uint8),
                    bool_array_value=np.zeros(0, bool),
                    integer_array_value=np.zeros(0, np.int64),
                    double_array_value=np.zeros(0),
                    string_array_value=[],
                ),
            )
        )
    return T["rcl_interfaces/msg/ParameterEvent"](
        stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        node=node,
        new_parameters=parameters if new else [],
        changed_parameters=[] if new else parameters,
        deleted_parameters=[],
    )


@pytest.mark.parametrize(("family", "detail"), [("rosbag2", "sqlite3"), ("rosbag2", "mcap"), ("mcap", "cdr")])
def test_replay_params_from_ros2_parameter_events(tmp_path, run_cli, family, detail):
    scans = make_scans()
    events = [
        (
            "/parameter_events",
            "rcl_interfaces/msg/ParameterEvent",
            FIRST + 1,
            parameter_event("/scan_to_scan_filter_chain", {"filter1.params.lower_threshold": 0.7}, new=True),
        )
    ]
    events += [
        (
            "/parameter_events",
            "rcl_interfaces/msg/ParameterEvent",
            FIRST + when,
            parameter_event("/scan_to_scan_filter_chain", {"filter1.params.lower_threshold": v}),
        )
        for when, v in CHANGES
    ]
    source = tmp_path / output_name(family, "in")
    write_recording(source, family, detail, scans, log_times=SCAN_AT, others=False, extra_messages=events)
    chain = write_chain(tmp_path, [{k: v for k, v in CHAIN[0].items() if k != "when"}])
    output = tmp_path / output_name(family, "out")
    result, summary = run_filter(run_cli, source, output, chain, "--replay-params")
    assert result.exit_code == 0, result.output
    got = output_scans(output, family, detail)
    assert [bits(m.ranges) for _, m in got] == [bits(r) for r in _replay_expected(scans)]
    assert summary["warnings"] == [
        "--replay-params: cut: the start-up config recorded at 0.000 s differs from the chain file: lower_threshold "
        "0.7 (the chain file: 0.5); the chain file's values hold until a recorded change"
    ]


def _tf(stamp: int, x: float):
    T = ROS2_STORE.types
    header = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp // NS, nanosec=stamp % NS), frame_id="odom"
    )
    transform = T["geometry_msgs/msg/TransformStamped"](
        header=header,
        child_frame_id="laser",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    return T["tf2_msgs/msg/TFMessage"](transforms=[transform])


@pytest.mark.parametrize("size", ["1", "7", "1000"])
def test_a_frame_aware_filter_in_a_window_looks_up_transforms_read_while_it_was_off(tmp_path, run_cli, size):
    """The laser drives along x in odom at 2 m/s; the box (in odom) runs from 2.95 s on, and its first scans interpolate
    between /tf samples logged while it was off."""
    scans = make_scans(9)
    samples = [(FIRST + k * 50_000_000, 0.1 * k) for k in range(N * 2 + 4)]  # 20 Hz, logged at their stamps
    tf = [("/tf", "tf2_msgs/msg/TFMessage", t, _tf(t, x)) for t, x in samples]
    source = tmp_path / "in.mcap"
    write_recording(source, "mcap", "cdr", scans, log_times=SCAN_AT, others=False, extra_messages=tf)
    box = {
        "name": "box",
        "type": "laser_filters/LaserScanBoxFilter",
        "active": ["2.95:4.45"],
        "params": {**BOX, "box_frame": "odom", "min_x": 6.5, "max_x": 9.5},  # ahead of the laser (5.9 m to 8.9 m)
    }
    output = tmp_path / "out.mcap"
    result, summary = run_filter(run_cli, source, output, write_chain(tmp_path, [box]), "--batch-size", size)
    assert result.exit_code == 0, result.output
    buffer = TransformBuffer()
    for t, x in samples:
        buffer.set_transform(TransformRecord("odom", "laser", t, (x, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), static=False)
    alone = build_filter(parse_chain(yaml.safe_dump({"scan_filter_chain": [box]}), "x").filters[0], "ros1")
    got = output_scans(output, "mcap", "cdr")
    seen = 0
    for (_, message), scan, t in zip(got, scans, SCAN_AT, strict=True):
        ranges = np.array(scan.ranges, np.float32)
        if inside([(2.95, 4.45)], t):
            one = ScanBatch.empty(1, len(ranges), 0)
            one.ranges[0] = ranges
            one.angle_min[:], one.angle_increment[:], one.angle_max[:] = -0.6, 0.05, 0.55
            one.range_min[:], one.range_max[:], one.scan_time[:] = 0.05, 10.0, 0.1
            one.stamp_sec[:], one.stamp_nsec[:], one.frame_id[:] = t // NS, t % NS, "laser"
            out = alone.update(one, FilterContext(tf=buffer))
            assert out.ok.all()
            ranges = out.ranges[0]
            seen += 1
        assert bits(message.ranges) == bits(ranges)
    assert summary["topics"][0]["filters"][0]["scans"] == seen == 15
    assert any(np.isnan(m.ranges).sum() > np.isnan(s.ranges).sum() for (_, m), s in zip(got, scans))


def test_one_topic_switches_and_another_does_not(tmp_path, run_cli):
    scans = make_scans(3)
    source = tmp_path / "in.mcap"
    write_recording(
        source,
        "mcap",
        "cdr",
        scans,
        log_times=SCAN_AT,
        others=False,
        more_scans={"/rear": make_scans(4)},
        extra_messages=dock_messages("cdr"),
    )
    switched = write_chain(tmp_path, CHAIN[:1], "front.yaml")
    plain = write_chain(tmp_path, [{k: v for k, v in CHAIN[0].items() if k != "when"}], "rear.yaml")
    output = tmp_path / "out.mcap"
    result = run_cli(
        "filter", source, output, "--chain", f"/scan={switched}", "--chain", f"/rear={plain}", "--batch-size", "5"
    )
    assert result.exit_code == 0, result.output
    want, _ = expected_ranges(scans, median_windows=(), box_windows=())
    assert [bits(m.ranges) for _, m in output_scans(output, "mcap", "cdr")] == [bits(r) for r in want]
    rear = [
        np.where(np.array(s.ranges, np.float32) <= np.float32(0.5), np.float32(-1.0), np.array(s.ranges, np.float32))
        for s in make_scans(4)
    ]
    got = output_scans(output, "mcap", "cdr", "/rear_filtered")
    assert [bits(m.ranges) for _, m in got] == [bits(r) for r in rear]


@pytest.mark.parametrize("chunk_size", [1, 1 << 20])
def test_a_cut_keeps_the_conditions_and_the_origin_from_before_start(tmp_path, run_cli, chunk_size):
    """--start with switching filters: a condition's last message before --start still holds at the range's first
    scans (read even from a chunk the cut otherwise leaves unread), and windows still count from the recording's
    first message, not from --start."""
    scans = make_scans(9)
    source = tmp_path / "mixed.mcap"
    _mixed_mcap(source, scans, "cdr", chunk_size)
    chain = write_chain(tmp_path, [{**CHAIN[0], "active": ["1.2:"]}])
    output = tmp_path / "out.mcap"
    result, summary = run_filter(run_cli, source, output, chain, "--start", "1.5")
    assert result.exit_code == 0, result.output
    start = FIRST + int(1.5 * NS)
    kept = [(scan, t) for scan, t in zip(scans, SCAN_AT, strict=True) if t >= start]
    want, on = [], 0
    for scan, t in kept:
        ranges = np.array(scan.ranges, np.float32)
        if latest(DOCK, t) and inside([(1.2, None)], t):  # /dock became true at 1.05 s, before --start
            ranges = np.where(ranges <= np.float32(0.5), np.float32(-1.0), ranges)
            on += 1
        want.append(ranges)
    assert on > 0 and on < len(kept)
    assert summary["topics"][0]["filters"][0]["scans"] == on
    got = output_scans(output, "mcap", "cdr")
    assert [bits(m.ranges) for _, m in got] == [bits(r) for r in want]
