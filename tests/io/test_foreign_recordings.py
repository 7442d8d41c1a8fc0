"""Recordings written by other tools: each finding of issue 11, on a real file of that kind.

The corpus test (tests/io/test_corpus.py) runs every such file through every output family; these tests say
what each finding was and check it precisely.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import DATA
from corpus import VARIANTS_SCRIPT, _bag1, _mcap_python, write_mcap_files
from corpus_view import view_any, view_mcap
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from recordings import read_back, scans_from_batch, write_recording
from rosbags.rosbag2 import Reader as Bag2Reader

from scanbatch.simulate import simulate_scans

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
INTERNALS = ("unpack", "buffer", "Errno", "NoneType", "KeyError", "object", "struct", "codec can't")


@pytest.fixture
def chain(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _data(tmp_path: Path, *parts: str) -> Path:
    """A copy of a tests/data recording (sqlite may touch the files beside a database it reads)."""
    source = DATA.joinpath(*parts)
    target = tmp_path / source.name
    (shutil.copytree if source.is_dir() else shutil.copy)(source, target)
    return target


def _node_files(tmp_path: Path, files: dict[str, tuple[str, dict]]) -> dict[str, Path]:
    from node_tools import node_script

    return write_mcap_files(node_script(VARIANTS_SCRIPT), tmp_path / "mcap", files)


def _summary(result) -> dict:
    return {t["topic"]: t for t in json.loads(result.stdout)["topics"]}


# -- 1. a summary that repeats channels but not schemas ----------------------------------------------------


@pytest.mark.parametrize("chunking", [True, False])
def test_channels_repeated_without_their_schemas(chunking, tmp_path, chain, run_cli):
    """mcap's Writer(repeat_schemas=False): the summary lists channels whose schemas are only in the data section
    (or its chunks). Was: the connection was built before its schema was seen and never updated; the scans were
    not recognised and the output lost its Schema records."""
    source = _mcap_python({"repeat_schemas": False, "use_chunking": chunking})(tmp_path)
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    assert _summary(result)["/scan"]["scans_out"] == 12
    with output.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary.statistics.schema_count == 2 == len(summary.schemas)
        names = {channel.topic: schema.name for schema, channel, _ in reader.iter_messages()}
    assert names == {
        "/scan": "sensor_msgs/msg/LaserScan",
        "/scan_filtered": "sensor_msgs/msg/LaserScan",
        "/chatter": "std_msgs/msg/String",
    }
    assert run_cli("filter", source, tmp_path / "one.mcap", "--chain", chain, "--topic", "/scan").exit_code == 0
    bag = tmp_path / "bag"
    assert run_cli("filter", source, bag, "--chain", chain).exit_code == 0
    with Bag2Reader(bag) as reader:
        assert sum(1 for c, _, _ in reader.messages() if c.topic == "/scan_filtered") == 12


def test_schemas_only_inside_an_earlier_chunk(tmp_path, chain, run_cli):
    """@mcap/core, channels repeated in the summary, schemas only in a chunk that holds no message."""
    source = _node_files(
        tmp_path,
        {
            "f": (
                "ros2",
                {
                    "chunkMessages": 4,
                    "messageIndex": True,
                    "chunkIndex": True,
                    "repeatChannels": True,
                    "statistics": True,
                },
            )
        },
    )["f"]
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0 and "warning" not in result.stderr, result.output
    assert _summary(result)["/scan"]["scans_out"] == 12


# -- 2. ROS 2 bags in mcap storage, and counts that promise more than was read -----------------------------


@pytest.mark.parametrize(
    "bag,counts",
    [
        ("rosbag2_py-mcap-talker", {"/topic": 10, "/rosout": 10, "/parameter_events": 0}),
        ("rosbag2_py-mcap-convert_a", {"a_empty": 100, "b_basictypes": 50}),
    ],
)
def test_mcap_storage_written_by_the_go_library_is_read_whole(bag, counts, tmp_path, chain, run_cli):
    """Was: 0 messages read, exit 0 (rosbags' reader misses them), although metadata.yaml and the file say 20 / 150."""
    source = _data(tmp_path, "rosbag2", bag)
    info = json.loads(run_cli("info", source, "--json").stdout)
    assert {t["topic"]: t["messages"] for t in info["topics"]} == counts
    for output in (tmp_path / "out.mcap", tmp_path / "out"):
        result = run_cli("filter", source, output, "--chain", chain)
        assert result.exit_code == 0, result.output
        view = view_any(output)
        assert {topic: view.count(topic) for topic in view.connections} == counts
    alone = tmp_path / "alone"
    alone.mkdir()
    storage = next(source.glob("*.mcap"))
    shutil.copy(storage, alone / storage.name)  # the same file outside its bag, as plain MCAP
    info = json.loads(run_cli("info", alone / storage.name, "--json").stdout)
    assert {t["topic"]: t["messages"] for t in info["topics"]} == counts


@pytest.mark.parametrize("bag", ["rosbag2_py-mcap-talker", "rosbag2_py-sqlite3-talker"])
def test_metadata_promising_more_messages_is_data_lost(bag, tmp_path, chain, run_cli):
    source = _data(tmp_path, "rosbag2", bag)
    meta = source / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 20", "message_count: 23", 1))
    info = run_cli("info", source)
    assert info.exit_code == 1
    assert "metadata.yaml's message counts count 23 messages, but 20 could be read; 3 messages are lost" in info.stderr
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 1 and "3 messages are lost" in result.stderr
    assert len(read_back(tmp_path / "out.mcap")) == 20
    strict = run_cli("filter", source, tmp_path / "strict.mcap", "--chain", chain, "--strict")
    assert strict.exit_code == 1 and not (tmp_path / "strict.mcap").exists()


def test_mcap_statistics_promising_more_messages_is_data_lost(tmp_path, chain, run_cli):
    source = _node_files(
        tmp_path,
        {
            "lost": (
                "ros2",
                {
                    "chunkMessages": 4,
                    "messageIndex": True,
                    "chunkIndex": True,
                    "repeatSchemas": True,
                    "repeatChannels": True,
                    "statistics": True,
                    "statisticsExtra": 5,
                },
            )
        },
    )["lost"]
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 1
    assert "the file's statistics count 21 messages, but 16 could be read; 5 messages are lost" in result.stderr


def test_a_bag_index_promising_more_messages_is_data_lost(tmp_path, chain, run_cli):
    source = _bag1("none")(tmp_path)
    data = bytearray(source.read_bytes())
    (position,) = struct.unpack_from("<Q", data, data.index(b"index_pos=") + 10)
    while position < len(data):  # the index section: connection and chunk info records, one after the other
        (header_size,) = struct.unpack_from("<I", data, position)
        header = bytes(data[position + 4 : position + 4 + header_size])
        data_at = position + 4 + header_size + 4
        if b"op=\x06" in header:  # chunk info: (connection, count) pairs; the first count grows by 2
            struct.pack_into("<I", data, data_at + 4, struct.unpack_from("<I", data, data_at + 4)[0] + 2)
            break
        position = data_at + struct.unpack_from("<I", data, data_at - 4)[0]
    source.write_bytes(bytes(data))
    result = run_cli("filter", source, tmp_path / "out.bag", "--chain", chain)
    assert result.exit_code == 1
    assert "the bag's index records count" in result.stderr and "2 messages are lost" in result.stderr


# -- 3. ROS 2 -> ROS 2 for valid bags with odd definitions -------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize(
    "bag,topic,msgtype",
    [
        ("rosbag2_transport-sqlite3-test_bag_for_seek", "topic1", "test_msgs/BasicTypes"),  # no /msg/, no definition
        ("rosbag2_py-sqlite3-convert_a", "a_empty", "test_msgs/msg/Empty"),  # no definitions at all
        ("rosbag2_py-sqlite3-talker", "/parameter_events", "rcl_interfaces/msg/ParameterEvent"),  # rosbags cannot parse
        (
            "rosbag2_tests-mcap-bag_with_topics_and_service_events",
            "/test_service1/_service_event",
            "test_msgs/srv/BasicTypes_Event",
        ),
    ],
)
def test_ros2_to_ros2_keeps_definitions_as_they_are(storage, bag, topic, msgtype, tmp_path, chain, run_cli):
    """Was refused (17 of rosbag2's 27 test bags), even sqlite3 -> sqlite3: originals' definitions were parsed."""
    source = _data(tmp_path, "rosbag2", bag)
    output = tmp_path / "out"
    result = run_cli("filter", source, output, "--chain", chain, "--storage", storage)
    assert result.exit_code == 0, result.output
    before, after = view_any(source), view_any(output)
    assert {(t, log, sha) for t, log, _, sha in after.messages} == {(t, log, sha) for t, log, _, sha in before.messages}
    assert {c.type for c in after.connections[topic]} == {msgtype}
    assert {c.definition for c in after.connections[topic]} == {c.definition for c in before.connections[topic]}
    with Bag2Reader(output) as reader:  # rosbags, the usual Python reader, opens it
        assert sum(1 for _ in reader.messages()) == before.total


# -- 4. attachments and metadata records -------------------------------------------------------------------


def test_attachments_and_metadata_kept_in_a_ros2_bag_or_named(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(10, beams=30)))
    bag = tmp_path / "bag"
    result = run_cli("filter", source, bag, "--chain", chain)
    assert result.exit_code == 0 and "warning" not in result.stderr, result.output
    stored = view_mcap(next(bag.glob("*.mcap")))
    assert [a[0] for a in stored.attachments] == ["calib.yaml"]
    assert sorted(m[0] for m in stored.metadata) == ["robot", "rosbag2"]  # the input's own, and the bag's
    rosbag2 = dict(next(m for m in stored.metadata if m[0] == "rosbag2")[1])
    assert yaml.safe_load(rosbag2["serialized_metadata"])["message_count"] == len(read_back(bag))
    sqlite = tmp_path / "sqlite"
    result = run_cli("filter", source, sqlite, "--chain", chain, "--storage", "sqlite3")
    assert result.exit_code == 0
    assert "attachment 'calib.yaml' was not copied: a ROS 2 bag in sqlite3 storage has no attachment" in result.stderr
    assert "metadata 'robot' was not copied" in result.stderr
    ros1 = write_recording(tmp_path / "ros1.mcap", "mcap", "ros1", scans_from_batch(simulate_scans(10, beams=30)))
    result = run_cli("filter", ros1, tmp_path / "out.bag", "--chain", chain)
    assert result.exit_code == 0
    assert "attachment 'calib.yaml' was not copied: a ROS1 bag has no attachment records" in result.stderr
    strict = run_cli("filter", ros1, tmp_path / "strict.bag", "--chain", chain, "--strict")
    assert strict.exit_code == 1 and "(refused: --strict)" in strict.stderr
    assert not (tmp_path / "strict.bag").exists()


# -- 5. channel metadata of a ROS 2 bag, byte for byte -------------------------------------------------------


def test_ros2_channel_metadata_travels_byte_for_byte(tmp_path, chain, run_cli):
    """Was: topic_type_hash dropped, offered_qos_profiles re-serialised with named enums."""
    source = _data(tmp_path, "rosbag2", "rosbag2_tests-mcap-bag_with_topics_and_service_events")
    with next(source.glob("*.mcap")).open("rb") as stream:
        channels = {c.topic: dict(c.metadata) for c in make_reader(stream).get_summary().channels.values()}
    assert all("topic_type_hash" in meta for meta in channels.values())
    for output in (tmp_path / "out.mcap", tmp_path / "out"):
        assert run_cli("filter", source, output, "--chain", chain).exit_code == 0
        files = [output] if output.suffix else list(output.glob("*.mcap"))
        with files[0].open("rb") as stream:
            kept = {c.topic: dict(c.metadata) for c in make_reader(stream).get_summary().channels.values()}
        assert kept == channels
    sqlite = tmp_path / "sqlite"
    assert run_cli("filter", source, sqlite, "--chain", chain, "--storage", "sqlite3").exit_code == 0
    db = sqlite3.connect(next(sqlite.glob("*.db3")))
    rows = {
        name: {"offered_qos_profiles": qos, "topic_type_hash": digest}
        for name, qos, digest in db.execute("SELECT name, offered_qos_profiles, type_description_hash FROM topics")
    }
    assert rows == channels


def test_sqlite3_qos_text_and_type_hash_reach_mcap_as_stored(tmp_path, chain, run_cli):
    source = _data(tmp_path, "rosbag2", "rosbag2_tests-sqlite3-bag_with_topics_and_service_events")
    db = sqlite3.connect(next(source.glob("*.db3")))
    rows = {
        name: {"offered_qos_profiles": qos, "topic_type_hash": digest}
        for name, qos, digest in db.execute("SELECT name, offered_qos_profiles, type_description_hash FROM topics")
    }
    output = tmp_path / "out.mcap"
    assert run_cli("filter", source, output, "--chain", chain).exit_code == 0
    with output.open("rb") as stream:
        kept = {c.topic: dict(c.metadata) for c in make_reader(stream).get_summary().channels.values()}
    assert kept == rows


# -- 6. damage: exit codes and words -------------------------------------------------------------------------


def test_a_cut_summary_loses_nothing(tmp_path, chain, run_cli):
    """Was exit 1 ("part of the input could not be read") with every message recovered."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(40, beams=50)))
    data = source.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: (summary_start + len(data)) // 2])
    output = tmp_path / "out.mcap"
    result = run_cli("filter", cut, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "the summary section is cut off or damaged" in result.stderr and "nothing is lost" in result.stderr
    assert len(read_back(output)) == len(read_back(source)) + 40


def test_a_cut_bag_index_loses_nothing(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "lz4", scans_from_batch(simulate_scans(40, beams=50)))
    data = source.read_bytes()
    (index_pos,) = struct.unpack_from("<Q", data, data.index(b"index_pos=") + 10)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: (index_pos + len(data)) // 2])
    output = tmp_path / "out.bag"
    result = run_cli("filter", cut, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "the index section is cut off or damaged" in result.stderr
    assert len(read_back(output)) == len(read_back(source)) + 40


def test_strict_says_once_what_it_refuses(tmp_path, chain, run_cli):
    """Was: `the record at byte 792650 the index data record at byte 792650 ... (refused: --strict) (refused: ...)`."""
    source = _data(tmp_path, "real", "scan_tools_laser_scan_matcher_demo.bag")
    result = run_cli("filter", source, tmp_path / "out.bag", "--chain", chain, "--strict")
    assert result.exit_code == 1
    assert result.stderr.count("(refused: --strict)") == 1 and result.stderr.count("792650") == 1
    assert "the record at byte" not in result.stderr


@pytest.mark.parametrize(
    "family,detail,suffix", [("mcap", "cdr", ".mcap"), ("rosbag1", "bz2", ".bag"), ("rosbag1", "none", ".bag")]
)
def test_damage_is_told_in_the_files_terms(family, detail, suffix, tmp_path, run_cli):
    """Cut and flipped files: the words name what is wrong with the file, never Python's internals."""
    import random

    source = write_recording(
        tmp_path / f"in{suffix}", family, detail, scans_from_batch(simulate_scans(20, beams=40)), chunk_size=4000
    )
    data = source.read_bytes()
    rng = random.Random(7)
    broken = tmp_path / f"broken{suffix}"
    for k in range(60):
        damaged = bytearray(data[: rng.randrange(len(data))] if k % 2 else data)
        for _ in range(rng.randrange(1, 4)):
            damaged[rng.randrange(len(damaged))] ^= rng.randrange(1, 256)
        broken.write_bytes(bytes(damaged))
        result = run_cli("info", broken)
        assert not any(word in result.stderr for word in INTERNALS), result.stderr


# -- 7. info's compression --------------------------------------------------------------------------------


def test_info_says_what_compression_the_file_holds(tmp_path, run_cli):
    """Was `zstd compression` for every MCAP without a chunk index."""
    files = _node_files(
        tmp_path,
        {
            "lz4-no-index": ("ros2", {"chunkMessages": 4, "compression": "lz4"}),
            "plain-chunks": ("ros2", {"chunkMessages": 4, "messageIndex": True, "chunkIndex": True}),
            "unchunked": ("ros2", {"chunkMessages": 0, "statistics": True}),
        },
    )
    files["zstd"] = _mcap_python({"compression": CompressionType.ZSTD})(tmp_path)
    files["zstd-no-index"] = write_recording(tmp_path / "z.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(5)))
    first = {name: run_cli("info", path).stdout.splitlines()[0] for name, path in files.items()}
    assert ": mcap, lz4 chunks" in first["lz4-no-index"]
    assert ": mcap, uncompressed" in first["plain-chunks"] and ": mcap, uncompressed" in first["unchunked"]
    assert ": mcap, zstd chunks" in first["zstd"] and ": mcap, zstd chunks" in first["zstd-no-index"]
    python_bare = _mcap_python({"index_types": IndexType.NONE, "compression": CompressionType.LZ4})
    assert ": mcap, lz4 chunks" in run_cli("info", python_bare(tmp_path)).stdout.splitlines()[0]
    stats_only = _node_files(
        tmp_path,
        {
            "s": (
                "ros2",
                {
                    "chunkMessages": 4,
                    "compression": "lz4",
                    "statistics": True,
                    "repeatSchemas": True,
                    "repeatChannels": True,
                },
            )
        },
    )["s"]
    assert ": mcap, lz4 chunks" in run_cli("info", stats_only).stdout.splitlines()[0]  # from its summary alone


# -- 8. a folder of several recordings -----------------------------------------------------------------------


def test_a_folder_of_recordings_is_refused_naming_what_it_holds(tmp_path, chain, run_cli):
    """Was: ten MCAPs merged into one output with exit 0, the .bag files ignored without a word."""
    folder = tmp_path / "runs"
    folder.mkdir()
    for i in range(3):
        shutil.copy(_mcap_python({})(tmp_path), folder / f"run{i}.mcap")
    for i in range(2):
        shutil.copy(DATA / "ros1" / "embag-test_2.bag", folder / f"run{i}.bag")
    for command in (["info", folder], ["filter", folder, tmp_path / "out.mcap", "--chain", chain]):
        result = run_cli(*command)
        assert result.exit_code == 3
        assert result.stderr.count("\n") == 1 and "a folder of 5 separate recordings" in result.stderr
        assert "3 .mcap: run0.mcap, run1.mcap, run2.mcap" in result.stderr and "2 .bag" in result.stderr
    assert not (tmp_path / "out.mcap").exists()


def test_numbered_splits_without_metadata_are_one_bag_in_number_order(tmp_path, chain, run_cli):
    """name_0 ... name_11 (no metadata.yaml): one bag, its files read 0, 1, 2, ..., 10, 11 (not 0, 1, 10, 11, 2)."""
    from mcap.writer import Writer

    bag = tmp_path / "split"
    bag.mkdir()
    for i in range(12):
        with (bag / f"split_{i}.mcap").open("wb") as stream:
            writer = Writer(stream)
            writer.start("ros2", "tests")
            schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
            channel = writer.register_channel("/chatter", "cdr", schema)
            writer.add_message(channel, 10**9 * (i + 1), b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 10**9 * (i + 1))
            writer.finish()
    output = tmp_path / "out.mcap"
    result = run_cli("filter", bag, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "no metadata.yaml" in result.stderr
    with output.open("rb") as stream:
        times = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert times == sorted(times) and len(times) == 12
    (bag / "other_0.mcap").write_bytes((bag / "split_0.mcap").read_bytes())  # a second name: two recordings
    assert run_cli("info", bag).exit_code == 3


# -- 9. standard input redirected from a bag ---------------------------------------------------------------


def test_stdin_from_a_bag_file_or_a_pipe_gets_the_same_words(tmp_path, chain):
    """Was exit 1 `not a readable MCAP file (no header record after the magic)` from a file, exit 2 from a pipe."""
    command = [sys.executable, "-m", "scanbatch", "filter", "-", str(tmp_path / "out.mcap"), "--chain", str(chain)]
    words = "scanbatch: error: -: standard input must carry an MCAP stream (bags can only be read from files)\n"
    bag = DATA / "ros1" / "embag-test_2.bag"
    piped = subprocess.run(command, input=bag.read_bytes(), capture_output=True, timeout=60)
    assert piped.returncode == 3 and piped.stderr.decode() == words
    for source in (bag, DATA / "rosbag2" / "rosbag2_py-sqlite3-talker" / "talker.db3"):
        with source.open("rb") as stdin:
            redirected = subprocess.run(command, stdin=stdin, capture_output=True, text=True, timeout=60)
        assert redirected.returncode == 3 and redirected.stderr == words


# -- 11. 2010-era ROS1 bags -----------------------------------------------------------------------------------


def test_a_2010_bag_output_opens_in_modern_readers(tmp_path, chain, run_cli):
    """hokuyo_node's definition embeds `MSG: roslib/Header`; the filtered topic carries today's sensor_msgs/LaserScan
    definition (same md5sum), the original keeps its own."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Reader

    source = _data(tmp_path, "real", "scan_tools_laser_scan_matcher_demo.bag")
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "--chain", chain).exit_code == 0
    with Reader(output) as reader:
        connections = {c.topic: c for c in reader.connections}
    assert "MSG: roslib/Header" in connections["/scan"].msgdef.data
    assert "MSG: std_msgs/Header" in connections["/scan_filtered"].msgdef.data
    assert connections["/scan"].digest == connections["/scan_filtered"].digest == "90c7ef2dc6895d81024acba2ac42f369"
    with AnyReader([output]) as reader:
        filtered = [c for c in reader.connections if c.topic == "/scan_filtered"]
        scans = [reader.deserialize(data, c.msgtype) for c, _, data in reader.messages(connections=filtered)]
    assert len(scans) == 360 and all(len(s.ranges) == 681 for s in scans)
    mcap = tmp_path / "out.mcap"
    assert run_cli("filter", source, mcap, "--chain", chain).exit_code == 0
    with mcap.open("rb") as stream:
        schemas = {c.topic: s.data.decode() for s, c, _ in make_reader(stream).iter_messages()}
    assert "MSG: roslib/Header" in schemas["/scan"] and "MSG: std_msgs/Header" in schemas["/scan_filtered"]
