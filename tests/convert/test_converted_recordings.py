"""ROS1 ⇄ ROS 2 conversion of whole recordings, read back by rosbags and mcap, and opened by ROS1's own rosbag
and Foxglove's reader."""

from __future__ import annotations

import json
import subprocess
from collections import Counter
from pathlib import Path

import pytest
from busy import RANGE_CHAIN, T0, S, busy_recording
from decoded import decoded
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from node_tools import FOXGLOVE, node_script
from recordings import read_back

import scanbatch
from scanbatch.latching import qos_is_latched

SYSTEM_PYTHON = "/usr/bin/python3"
REAL = Path(__file__).parents[1] / "data" / "real"
SOURCES = {
    "rosbag1-none": ("rosbag1", "none", "in.bag"),
    "rosbag1-lz4": ("rosbag1", "lz4", "in.bag"),
    "mcap-ros1": ("mcap", "ros1", "in.mcap"),
    "mcap-cdr": ("mcap", "cdr", "in.mcap"),
    "rosbag2-sqlite3": ("rosbag2", "sqlite3", "in"),
    "rosbag2-mcap": ("rosbag2", "mcap", "in"),
}
# (source, output name, options, the output's encoding)
CONVERSIONS = [
    ("rosbag1-none", "out", [], "cdr"),
    ("rosbag1-lz4", "out", ["--storage", "sqlite3"], "cdr"),
    ("rosbag1-lz4", "out.mcap", ["--encoding", "cdr"], "cdr"),
    ("mcap-ros1", "out", [], "cdr"),
    ("mcap-ros1", "out.mcap", ["--encoding", "cdr"], "cdr"),
    ("rosbag2-sqlite3", "out.bag", [], "ros1"),
    ("rosbag2-mcap", "out.bag", [], "ros1"),
    ("mcap-cdr", "out.bag", [], "ros1"),
    ("mcap-cdr", "out.mcap", ["--encoding", "ros1"], "ros1"),
    ("rosbag2-sqlite3", "out.mcap", ["--encoding", "ros1"], "ros1"),
]


def _chain(tmp_path: Path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(RANGE_CHAIN)
    return path


def _filter(run_cli, source, output, chain, *options) -> dict:
    result = run_cli("filter", source, output, "-c", chain, "--json", "-q", *options)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def _split(path: Path):
    messages = decoded(path)
    return [m for m in messages if m.topic != "/scan_filtered"], [m for m in messages if m.topic == "/scan_filtered"]


def _source(tmp_path: Path, key: str) -> Path:
    family, detail, name = SOURCES[key]
    return busy_recording(tmp_path / name, family, detail)


@pytest.mark.parametrize(("key", "name", "options", "encoding"), CONVERSIONS, ids=lambda v: str(v))
def test_every_message_converts_field_for_field(key, name, options, encoding, tmp_path, run_cli):
    source = _source(tmp_path, key)
    chain = _chain(tmp_path)
    out = tmp_path / name
    doc = _filter(run_cli, source, out, chain, *options)
    originals, filtered = _split(out)
    assert originals == decoded(source)  # every message, every field (header.seq aside: ROS 2 has none)
    unconverted = tmp_path / ("same." + ("bag" if SOURCES[key][0] == "rosbag1" else "mcap"))
    _filter(run_cli, source, unconverted, chain)
    assert filtered == _split(unconverted)[1] and len(filtered) == 200
    assert doc["selection"]["converted_to"] == encoding
    stored = read_back(out)
    assert Counter(m.topic for m in stored) == Counter(m.topic for m in read_back(source)) + Counter(
        {"/scan_filtered": 200}
    )
    _check_encoding_and_latching(out, stored, encoding)


def _check_encoding_and_latching(out: Path, stored, encoding: str) -> None:
    latched = {}
    for m in stored:
        info = m.connection
        if "metadata" in info:  # MCAP
            assert info["encoding"] == encoding and info["schema"][1] == (
                "ros1msg" if encoding == "ros1" else "ros2msg"
            )
            meta = info["metadata"]
            latched[m.topic] = (
                meta.get("latching") == "true" if encoding == "ros1" else qos_is_latched(meta["offered_qos_profiles"])
            )
            if encoding == "ros1":
                assert "callerid" not in meta
        elif "callerid" in info:  # ROS1 bag
            latched[m.topic] = info["latching"] == 1
            assert info["callerid"] is None
        else:  # ROS 2 bag
            assert info["format"] == "cdr"
            latched[m.topic] = any(q.durability.value == 1 for q in info["qos"])
    assert latched == {t: t in ("/tf_static", "/map") for t in latched}


def test_ros1s_rosbag_reads_converted_bags(tmp_path, run_cli):
    if not Path(SYSTEM_PYTHON).exists():
        pytest.fail(f"{SYSTEM_PYTHON} (Debian's python3-rosbag) is needed for this test")
    source = _source(tmp_path, "rosbag2-sqlite3")
    out = tmp_path / "out.bag"
    _filter(run_cli, source, out, _chain(tmp_path))
    script = (
        "import json, sys, rosbag\n"
        "bag = rosbag.Bag(sys.argv[1])\n"
        "out = {}\n"
        "for topic, msg, t in bag.read_messages():\n"  # deserialised from the bag's own definitions
        "    e = out.setdefault(topic, {'count': 0, 'type': msg._type, 'md5': msg._md5sum})\n"
        "    e['count'] += 1\n"
        "    if topic == '/scan_filtered': e['frame'] = msg.header.frame_id; e['beams'] = len(msg.ranges)\n"
        "    if topic == '/status': e['last'] = msg.data\n"
        "info = {c.topic: (c.header.get('latching') or b'').decode() for c in bag._get_connections()}\n"
        "print(json.dumps({'topics': out, 'latching': info}))\n"
    )
    done = subprocess.run([SYSTEM_PYTHON, "-c", script, str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    topics = seen["topics"]
    assert {t: e["count"] for t, e in topics.items()} == {
        "/scan": 200,
        "/scan_filtered": 200,
        "/tf": 420,
        "/tf_static": 1,
        "/map": 2,
        "/status": 20,
        "/camera/status": 100,
    }
    assert (
        topics["/scan"]["md5"] == "90c7ef2dc6895d81024acba2ac42f369"
        and topics["/scan"]["type"] == "sensor_msgs/LaserScan"
    )
    assert topics["/tf"]["md5"] == "94810edda583a504dfda3829e70d7eec"
    assert topics["/scan_filtered"]["frame"] == "laser" and topics["/scan_filtered"]["beams"] == 90
    assert topics["/status"]["last"] == "ok 19"
    assert seen["latching"]["/tf_static"] == "1" and seen["latching"]["/status"] == "0"


@pytest.mark.parametrize("key", ["rosbag1-lz4", "mcap-ros1"])
def test_foxglove_reads_converted_mcaps(key, tmp_path, run_cli):
    script = node_script(FOXGLOVE / "read_mcap.mjs")
    source = _source(tmp_path, key)
    out = tmp_path / "out.mcap"
    _filter(run_cli, source, out, _chain(tmp_path), "--encoding", "cdr")
    done = subprocess.run(["node", str(script), str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    counts = Counter(m.topic for m in read_back(out))
    for view in ("indexed", "stream"):
        assert {t: v["count"] for t, v in seen[view]["byTopic"].items()} == counts
    assert seen["indexed"]["profile"] == "ros2"


def test_cut_select_and_convert_in_one_pass(tmp_path, run_cli):
    source = _source(tmp_path, "rosbag1-lz4")
    out = tmp_path / "out"
    options = ["--start", "5", "--end", "12.5", "--exclude-topic-regex", "/camera/.*"]
    doc = _filter(run_cli, source, out, _chain(tmp_path), *options)
    start, end = T0 + 5 * S, T0 + 12 * S + S // 2
    everything = decoded(source)
    expected = [
        m
        for m in everything
        if m.topic != "/camera/status"
        and (start <= m.log_time < end or m.topic == "/tf_static" or m.value == {"data": "map 1"})
    ]
    assert _split(out)[0] == expected
    assert doc["selection"]["left_out"]["/camera/status"]["messages"] == 100  # all of them, in the range or not
    assert doc["selection"]["converted_to"] == "cdr"


def test_the_real_psen_bag_becomes_a_ros2_bag(tmp_path, run_cli):
    """The issue's example: `scanbatch filter psen.bag out/psen_ros2`, refused before, converted now."""
    source = REAL / "psen_scan_v2_template_success.bag"
    out = tmp_path / "psen_ros2"
    doc = _filter(run_cli, source, out, _chain(tmp_path))
    stored = decoded(out)
    filtered = [m for m in stored if m.topic == "/laser_scanner/scan_filtered"]
    assert [m for m in stored if m not in filtered] == decoded(source)
    assert len(filtered) == doc["topics"][0]["scans_out"] > 700
    meta = (out / "metadata.yaml").read_text()
    assert "/rosout" in meta and meta.count("name: /rosout\n") == 1  # three ROS1 publishers, one ROS 2 topic
    rosout = {m.topic: m.connection["qos"] for m in read_back(out)}["/rosout"]
    assert [q.durability.value for q in rosout] == [1]  # latched ROS1 publishers: one transient-local profile


def test_a_ros1_bag_of_2010_converts_to_todays_laserscan(tmp_path, run_cli):
    source = REAL / "scan_tools_laser_scan_matcher_demo.bag"
    out = tmp_path / "demo"
    result = run_cli("filter", source, out, "-c", _chain(tmp_path), "-q")
    assert result.exit_code in (0, 1), result.output  # the bag's index is damaged (see its README)
    stored = read_back(out)
    assert stored and all(m.msgtype == "sensor_msgs/msg/LaserScan" for m in stored)
    assert {m.connection["msgdef"].count("seq") for m in stored} == {0}


def _mcap_with(path: Path, channels: list[tuple[str, str, str, str, bytes]]) -> Path:
    """An MCAP of one message per (topic, message encoding, schema name, schema text, payload)."""
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="", library="tests")
        for k, (topic, encoding, name, text, data) in enumerate(channels):
            schema = writer.register_schema(name, "ros2msg" if encoding == "cdr" else "jsonschema", text.encode())
            channel = writer.register_channel(topic, encoding, schema, {"offered_qos_profiles": ""})
            writer.add_message(channel, T0 + k, data, T0 + k)
        writer.finish()
    return path


def test_types_that_cannot_be_converted_are_named_in_one_line_or_left_out(tmp_path, run_cli):
    source = _mcap_with(
        tmp_path / "in.mcap",
        [
            ("/ok", "cdr", "std_msgs/msg/String", "string data", b"\0\1\0\0\3\0\0\0hi\0\0"),
            ("/wide", "cdr", "x_msgs/msg/Wide", "wstring w", b"\0\1\0\0\0\0\0\0"),
            ("/diag", "json", "Diag", "{}", b"{}"),
        ],
    )
    out = tmp_path / "out.bag"
    result = run_cli("filter", source, out, "-c", _chain(tmp_path), "-q")
    assert result.exit_code == 2 and not out.exists()
    (line,) = result.stderr.strip().splitlines()
    assert line.endswith("leave them out with --skip-unconvertible") and "/wide (x_msgs/msg/Wide: " in line
    assert "/diag (Diag: json messages, which a ROS bag cannot hold)" in line
    doc = _filter(run_cli, source, out, _chain(tmp_path), "--skip-unconvertible")
    assert set(doc["selection"]["left_out"]) == {"/wide", "/diag"}
    assert [m.topic for m in read_back(out)] == ["/ok"]


def test_an_encoding_the_output_cannot_hold_is_refused(tmp_path, run_cli):
    source = _source(tmp_path, "mcap-cdr")
    result = run_cli("filter", source, tmp_path / "out.bag", "-c", _chain(tmp_path), "--encoding", "cdr")
    assert result.exit_code == 2 and "--encoding cdr: a ROS1 bag holds ros1 messages" in result.stderr


@pytest.mark.parametrize(
    ("key", "name", "encoding"), [("rosbag1-none", "api_out", None), ("mcap-cdr", "api.mcap", "ros1")]
)
def test_the_api_converts_as_the_cli_does(key, name, encoding, tmp_path):
    source = _source(tmp_path, key)
    summary = scanbatch.filter_recording(source, tmp_path / name, chain=_chain(tmp_path), encoding=encoding)
    assert _split(tmp_path / name)[0] == decoded(source)
    assert summary.selection.converted_to == ("cdr" if encoding is None else "ros1")


def test_mcap_channel_metadata_after_conversion(tmp_path, run_cli):
    source = _source(tmp_path, "rosbag1-none")
    out = tmp_path / "out.mcap"
    _filter(run_cli, source, out, _chain(tmp_path), "--encoding", "cdr")
    with out.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics["/scan"].metadata) == {"offered_qos_profiles"}  # no callerid, no latching key
    assert summary.schemas[topics["/scan"].schema_id].name == "sensor_msgs/msg/LaserScan"
