"""What scanbatch uses of rosbags and of the mcap library, and nothing more: checked on the installed versions,
so that a release that changes any of it fails here, by name, instead of somewhere inside a recording.

pyproject.toml bounds both (rosbags>=0.10.9,<0.12, mcap>=1.2,<2). The first test lists every name scanbatch
imports from them; a new use fails it until it is added here with a test of what scanbatch relies on. Since
issue 14 scanbatch reads and writes every format itself: rosbags gives it ROS message definitions, hashes and
(for scans of another LaserScan definition) (de)serialisation, through its public ``rosbags.typesys``; mcap
gives it the record classes it reads and writes MCAP with. The tests' independent readers (rosbags' bag
readers and writers, mcap's reader and writer) are not scanbatch's contract.
"""

from __future__ import annotations

import ast
import dataclasses
import io
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA

import scanbatch

SCAN = "sensor_msgs/msg/LaserScan"
SOURCE = Path(scanbatch.__file__).parent

ROSBAGS_USED = {
    "rosbags.typesys": {"Stores", "get_typestore", "get_types_from_idl", "get_types_from_msg"},
}
MCAP_USED = {
    "mcap.data_stream": {"ReadDataStream", "RecordBuilder"},
    "mcap.exceptions": {"DecoderNotFoundError", "EndOfFile", "McapError"},
    "mcap.opcode": {"Opcode"},
    "mcap.reader": {"make_reader"},
    "mcap.records": {
        "Attachment",
        "AttachmentIndex",
        "Channel",
        "Chunk",
        "ChunkIndex",
        "DataEnd",
        "Footer",
        "Header",
        "Message",
        "MessageIndex",
        "Metadata",
        "MetadataIndex",
        "Schema",
        "Statistics",
        "SummaryOffset",
    },
    "mcap.summary": {"Summary"},
}


def _imports(package: str) -> dict[str, set[str]]:
    """Every ``from PACKAGE... import NAME`` (and ``import PACKAGE...``) in scanbatch's source."""
    found: dict[str, set[str]] = {}
    for path in SOURCE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module == package or node.module.startswith(f"{package}."):
                    found.setdefault(node.module, set()).update(alias.name for alias in node.names)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name == package or alias.name.startswith(f"{package}."):
                        found.setdefault(alias.name, set())
    return found


def test_scanbatch_uses_exactly_this_of_rosbags_and_mcap():
    """No rosbags.rosbag1/rosbag2, serde, interfaces or private module; no mcap Writer or StreamReader."""
    assert _imports("rosbags") == ROSBAGS_USED
    assert _imports("mcap") == MCAP_USED
    assert _imports("apsw") == {}  # came with rosbags' sqlite3 reader, which scanbatch no longer uses


# -- rosbags.typesys --------------------------------------------------------------------------------------


def _store(name: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, name))


def test_the_stores_scanbatch_names_and_fresh_ones_each_time():
    """EMPTY (a store to register a recording's own definitions in), LATEST and ROS1_NOETIC (the standard
    LaserScan); each call gives a new store, so registering never touches another's types."""
    empty, other = _store("EMPTY"), _store("EMPTY")
    assert set(empty.fielddefs) <= {"builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration"}
    from rosbags.typesys import get_types_from_msg

    empty.register(get_types_from_msg("string data", "std_msgs/msg/String"))
    assert "std_msgs/msg/String" in empty.fielddefs and "std_msgs/msg/String" not in other.fielddefs
    for name in ("LATEST", "ROS1_NOETIC"):
        assert SCAN in _store(name).fielddefs


def _database_definitions() -> list[tuple[str, str, str]]:
    """(type, definition, type hash) as rosbag2 itself recorded them in one of its test bags (see tests/data)."""
    bag = DATA / "rosbag2" / "rosbag2_tests-sqlite3-bag_with_topics_and_service_events"
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(f"file:{db}?immutable=1", uri=True) as conn:
        return conn.execute(
            "SELECT topic_type, encoded_message_definition, type_description_hash FROM message_definitions"
        ).fetchall()


def test_rihs01_of_a_definition_text_is_the_hash_rosbag2_recorded():
    """scanbatch.io.definitions: register the text's types in a fresh store, then hash_rihs01; a text rosbags'
    parser does not take (a service) raises, and scanbatch leaves that hash unknown."""
    from rosbags.typesys import get_types_from_msg

    checked = 0
    for msgtype, text, recorded in _database_definitions():
        store = _store("EMPTY")
        if "/srv/" in msgtype:
            with pytest.raises(Exception):  # noqa: B017 - rosbags' parsers raise their own kinds
                store.register(get_types_from_msg(text, msgtype))
            continue
        store.register(get_types_from_msg(text, msgtype))
        assert store.hash_rihs01(msgtype) == recorded
        checked += 1
    assert checked == 2


def _recorded_laserscan() -> tuple[str, str]:
    """The LaserScan definition text and md5sum a ROS1 rosbag recorded (tests/data/real)."""
    from scanbatch.io import Connection, open_reader

    with open_reader(str(DATA / "real" / "sick_scan_xd-rms_1xxx_lms_1xx_movement_off.bag")) as reader:
        for record in reader.records():
            if isinstance(record, Connection) and record.is_laserscan:
                return record.msgdef, record.digest
    raise AssertionError("no LaserScan connection")


def test_ros1_definitions_and_md5sums_as_ros1_records_them():
    """generate_msgdef(type) of the Noetic store (a filtered topic of a 2010 bag, clouds) and of a store holding
    a recording's own ROS1 text (an MCAP ros1 channel without md5sum) gives the text and md5sum ROS1 records."""
    from rosbags.typesys import get_types_from_msg

    text, md5 = _recorded_laserscan()
    assert md5 == "90c7ef2dc6895d81024acba2ac42f369"
    noetic_text, noetic_md5 = _store("ROS1_NOETIC").generate_msgdef(SCAN)
    assert noetic_md5 == md5 and noetic_text.startswith("std_msgs/Header header\n")
    own = _store("EMPTY")
    own.register(get_types_from_msg(text, SCAN))
    assert own.generate_msgdef(SCAN)[1] == md5


def test_ros2_definitions_of_registered_types():
    """generate_msgdef(type, ros_version=2) and hash_rihs01 of types registered from their .msg texts give what
    the full ROS 2 store gives (the clouds' PointCloud2)."""
    from scanbatch.tf.cloud import POINTCLOUD2, _definition

    latest = _store("LATEST")
    assert _definition(False) == (
        latest.generate_msgdef(POINTCLOUD2, ros_version=2)[0],
        latest.hash_rihs01(POINTCLOUD2),
    )
    assert _definition(True) == _store("ROS1_NOETIC").generate_msgdef(POINTCLOUD2, ros_version=1)


def test_the_field_definitions_scanbatch_walks():
    """scanbatch.scan_definition compares definitions by ``fielddefs``: type -> (constants, [(field, (kind,
    spec))]) with kind 1 a base type (spec: (name, bound)), 2 a nested message (spec: its type), 3 an array and
    4 a sequence (spec: (element (kind, spec), length))."""
    fields = dict(_store("LATEST").fielddefs[SCAN][1])
    assert fields["header"] == (2, "std_msgs/msg/Header")
    assert fields["angle_min"] == (1, ("float32", 0))
    kind, (element, length) = fields["ranges"]
    assert (kind, element, length) == (4, (1, ("float32", 0)), 0)
    from rosbags.typesys import get_types_from_msg

    store = _store("EMPTY")
    store.register(get_types_from_msg("geometry_msgs/Point[3] corners\nstd_msgs/Header[] headers", "a/msg/B"))
    nested = dict(store.fielddefs["a/msg/B"][1])
    assert nested["corners"][0] == 3 and nested["corners"][1][0][0] == 2 and nested["corners"][1][1] == 3
    assert nested["corners"][1][0][1] == "geometry_msgs/msg/Point"
    assert nested["headers"][0] == 4 and nested["headers"][1][0] == (2, "std_msgs/msg/Header")


def test_idl_definitions_parse():
    from rosbags.typesys import get_types_from_idl

    idl = "module a { module msg { struct B { float x; sequence<float> ys; }; }; };"
    store = _store("EMPTY")
    store.register(get_types_from_idl(idl))
    assert [name for name, _ in store.fielddefs["a/msg/B"][1]] == ["x", "ys"]


@pytest.mark.parametrize("ros1", [True, False])
def test_messages_deserialise_and_serialise_back_byte_for_byte(ros1):
    """A Transcoder reads a scan of another definition with deserialize_*, builds the standard message from
    ``types`` and writes it with serialize_*; messages are dataclasses (its filtered twin is a replace())."""
    store = _store("ROS1_NOETIC" if ros1 else "LATEST")
    types = store.types
    extra = {"seq": 3} if ros1 else {}
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=5, nanosec=6), frame_id="laser", **extra
    )
    values = dict(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0, scan_time=0.1)
    values |= dict(range_min=0.1, range_max=10.0)
    ranges, intensities = np.array([1.0, 2.0, np.nan], np.float32), np.array([], np.float32)
    scan = types[SCAN](header=header, ranges=ranges, intensities=intensities, **values)
    data = bytes(store.serialize_ros1(scan, SCAN) if ros1 else store.serialize_cdr(scan, SCAN))
    back = store.deserialize_ros1(data, SCAN) if ros1 else store.deserialize_cdr(data, SCAN)
    assert back.header.frame_id == "laser" and back.header.stamp.nanosec == 6
    assert np.array_equal(back.ranges, ranges, equal_nan=True)
    again = dataclasses.replace(back, range_max=20.0)
    data_again = bytes(store.serialize_ros1(again, SCAN) if ros1 else store.serialize_cdr(again, SCAN))
    assert len(data_again) == len(data) and data_again != data


# -- mcap -------------------------------------------------------------------------------------------------


def test_the_opcodes_are_the_specification_s():
    from mcap.opcode import Opcode

    spec = {
        "HEADER": 0x01,
        "FOOTER": 0x02,
        "SCHEMA": 0x03,
        "CHANNEL": 0x04,
        "MESSAGE": 0x05,
        "CHUNK": 0x06,
        "MESSAGE_INDEX": 0x07,
        "CHUNK_INDEX": 0x08,
        "ATTACHMENT": 0x09,
        "ATTACHMENT_INDEX": 0x0A,
        "STATISTICS": 0x0B,
        "METADATA": 0x0C,
        "METADATA_INDEX": 0x0D,
        "SUMMARY_OFFSET": 0x0E,
        "DATA_END": 0x0F,
    }
    assert {name: int(getattr(Opcode, name)) for name in spec} == spec


def _records() -> list:
    from mcap import records as r

    return [
        r.Header(profile="ros2", library="scanbatch"),
        r.Schema(id=1, name=SCAN, encoding="ros2msg", data=b"float32 x"),
        r.Channel(id=2, schema_id=1, topic="/scan", message_encoding="cdr", metadata={"a": "b"}),
        r.Message(channel_id=2, sequence=3, log_time=4, publish_time=5, data=b"payload"),
        r.Chunk(
            message_start_time=1,
            message_end_time=2,
            uncompressed_size=3,
            uncompressed_crc=4,
            compression="zstd",
            data=b"xyz",
        ),
        r.MessageIndex(channel_id=2, records=[(4, 0), (5, 31)]),
        r.ChunkIndex(
            message_start_time=1,
            message_end_time=2,
            chunk_start_offset=3,
            chunk_length=4,
            message_index_offsets={2: 5},
            message_index_length=6,
            compression="zstd",
            compressed_size=7,
            uncompressed_size=8,
        ),
        r.Attachment(log_time=1, create_time=2, name="calib.yaml", media_type="text/yaml", data=b"a: 1"),
        r.AttachmentIndex(
            offset=1, length=2, log_time=3, create_time=4, data_size=5, name="calib.yaml", media_type="text/yaml"
        ),
        r.Statistics(
            message_count=1,
            schema_count=2,
            channel_count=3,
            attachment_count=4,
            metadata_count=5,
            chunk_count=6,
            message_start_time=7,
            message_end_time=8,
            channel_message_counts={2: 1},
        ),
        r.Metadata(name="robot", metadata={"site": "lab"}),
        r.MetadataIndex(offset=1, length=2, name="robot"),
        r.SummaryOffset(group_opcode=3, group_start=4, group_length=5),
        r.DataEnd(data_section_crc=0),
        r.Footer(summary_start=1, summary_offset_start=2, summary_crc=3),
    ]


def test_every_record_class_writes_and_reads_back_its_fields():
    """The writer builds records and serialises them with write(RecordBuilder); the reader parses them with
    Class.read(ReadDataStream) (Message.read with its length) after reading opcode and length itself."""
    from mcap.data_stream import ReadDataStream, RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import Message

    for record in _records():
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        assert builder.count == 0 or builder.count == len(data)
        stream = ReadDataStream(io.BytesIO(data))
        opcode, length = stream.read1(), stream.read8()
        assert stream.count == 9 and length == len(data) - 9
        back = type(record).read(stream, length) if isinstance(record, Message) else type(record).read(stream)
        assert back == record, type(record).__name__
        assert Opcode(opcode).name.replace("_", "").lower() == type(record).__name__.lower()


def test_records_are_dataclasses_scanbatch_may_replace_and_count_in():
    """dataclasses.replace on Chunk (recompressed) and Schema (renumbered); the writer counts into Statistics."""
    from mcap.records import Chunk, Schema, Statistics

    chunk = next(r for r in _records() if isinstance(r, Chunk))
    assert dataclasses.replace(chunk, compression="lz4", data=b"q").compression == "lz4"
    schema = next(r for r in _records() if isinstance(r, Schema))
    assert dataclasses.replace(schema, id=9).id == 9
    stats = Statistics(0, 0, {}, 0, 0, 0, 0, 0, 0)
    stats.message_count += 2
    stats.channel_message_counts[1] = 2
    assert (stats.message_count, stats.channel_message_counts) == (2, {1: 2})


def test_the_summary_make_reader_gives(tmp_path):
    """scanbatch reads an MCAP file's summary with make_reader(stream).get_summary(): a Summary with schemas and
    channels by id, statistics and chunk indexes (their offsets and message index offsets point at records)."""
    from mcap.reader import make_reader
    from mcap.summary import Summary
    from mcap.writer import Writer  # the tests' writer, not scanbatch's

    path = tmp_path / "a.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=64)
        writer.start(profile="ros2", library="tests")
        schema = writer.register_schema(SCAN, "ros2msg", b"float32 x")
        channel = writer.register_channel("/scan", "cdr", schema, {"k": "v"})
        for t in range(5):
            writer.add_message(channel, 10 + t, b"m" * 40, 10 + t)
        writer.finish()
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert isinstance(summary, Summary)
    assert summary.schemas[schema].name == SCAN and summary.channels[channel].metadata == {"k": "v"}
    assert summary.statistics is not None and summary.statistics.message_count == 5
    assert summary.statistics.channel_message_counts == {channel: 5} and summary.statistics.chunk_count > 1
    raw = path.read_bytes()
    for index in summary.chunk_indexes:
        assert raw[index.chunk_start_offset] == 0x06 and index.compression in ("zstd", "lz4", "")
        assert index.message_start_time <= index.message_end_time and index.chunk_length > 0
        assert raw[index.message_index_offsets[channel]] == 0x07


def test_the_exceptions_scanbatch_catches():
    """McapError and its EndOfFile (nothing left to read) and DecoderNotFoundError; a field cut short is a
    struct.error (scanbatch's reader takes both as a cut-off file)."""
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import DecoderNotFoundError, EndOfFile, McapError

    assert issubclass(EndOfFile, McapError) and issubclass(DecoderNotFoundError, McapError)
    with pytest.raises(EndOfFile):
        ReadDataStream(io.BytesIO(b"")).read1()
    with pytest.raises(struct.error):
        ReadDataStream(io.BytesIO(b"\x01")).read8()
