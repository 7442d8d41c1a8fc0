"""scanbatch's MCAP writer, read back with the mcap library's reader: new channels and schemas, messages one by
one and in blocks, input chunks copied byte for byte, extras, compression, and its lifecycle as a context
manager."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from scanbatch import __version__
from scanbatch.io import Chunk, Connection, Extra, RawMessage, SourceInfo, open_reader, open_writer
from scanbatch.io.mcap.reader import McapChunk

SCAN = "sensor_msgs/msg/LaserScan"


def _connection(topic: str = "/scan", connection_id: int = 7) -> Connection:
    return Connection(
        id=connection_id,
        topic=topic,
        msgtype=SCAN,
        encoding="cdr",
        msgdef="float32[] ranges",
        schema_encoding="ros2msg",
        metadata={"offered_qos_profiles": "- depth: 5"},
    )


def _read(path: Path):
    with path.open("rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = [
            (c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data)) for _, c, m in reader.iter_messages()
        ]
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        attachments = [
            (a.name, a.media_type, a.log_time, a.create_time, bytes(a.data)) for a in reader.iter_attachments()
        ]
    return header, summary, messages, metadata, attachments


def test_new_connections_and_messages(tmp_path):
    out = tmp_path / "out.mcap"
    source = SourceInfo(family="rosbag1", path="in.bag", profile="ros2")
    like = _connection()
    with open_writer(out, "mcap", source) as writer:
        handle = writer.add_connection(like, "/scan_filtered")
        assert writer.add_connection(like, "/scan_filtered") == handle  # alike connections share a channel
        for k in range(3):
            writer.write(handle, 100 + k, 200 + k, b"scan %d" % k, sequence=k)
    header, summary, messages, _, _ = _read(out)
    assert (header.profile, header.library) == ("ros2", f"scanbatch {__version__}")
    assert messages == [("/scan_filtered", 100 + k, 200 + k, k, b"scan %d" % k) for k in range(3)]
    (channel,) = summary.channels.values()
    schema = summary.schemas[channel.schema_id]
    assert (channel.topic, channel.message_encoding, dict(channel.metadata)) == (
        "/scan_filtered",
        "cdr",
        {"offered_qos_profiles": "- depth: 5"},
    )
    assert (schema.name, schema.encoding, schema.data) == (SCAN, "ros2msg", b"float32[] ranges")
    stats = summary.statistics
    assert (stats.message_count, stats.channel_message_counts, stats.message_start_time, stats.message_end_time) == (
        3,
        {channel.id: 3},
        100,
        102,
    )
    assert [c.compression for c in summary.chunk_indexes] == ["zstd"]  # zstd for another family's messages


def test_a_block_of_payloads_is_the_same_messages(tmp_path):
    payloads = np.arange(4 * 6, dtype=np.uint8).reshape(4, 6)
    like = [RawMessage(_connection(), 10 + k, 20 + k, b"", sequence=k) for k in range(4)]
    files = []
    for name, block in (("rows", False), ("block", True)):
        out = tmp_path / f"{name}.mcap"
        with open_writer(out, "mcap", SourceInfo(family="mcap", path="in.mcap", profile="ros2")) as writer:
            handle = writer.add_connection(_connection(), "/f")
            if block:
                writer.write_block(handle, like, payloads)
            else:
                for message, row in zip(like, payloads, strict=True):
                    writer.write(handle, message.log_time, message.publish_time, row.tobytes(), message.sequence)
        files.append(_read(out)[2])
    assert files[0] == files[1] == [("/f", 10 + k, 20 + k, k, payloads[k].tobytes()) for k in range(4)]


def _input(path: Path) -> Path:
    with path.open("wb") as stream:
        writer = McapWriter(stream, chunk_size=300, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="tests")
        schema = writer.register_schema(SCAN, "ros2msg", b"float32[] ranges")
        channel = writer.register_channel("/scan", "cdr", schema, {"k": "v"})
        for k in range(12):
            writer.add_message(channel, 1000 + k, bytes([k]) * 60, 1000 + k, sequence=k)
        writer.add_metadata("robot", {"site": "lab"})
        writer.add_attachment(create_time=1, log_time=2, name="map.pgm", media_type="image/x", data=b"P5")
        writer.finish()
    return path


def test_input_chunks_are_copied_byte_for_byte_with_their_channel_ids(tmp_path):
    source = _input(tmp_path / "in.mcap")
    out = tmp_path / "out.mcap"
    with open_reader(str(source)) as reader, open_writer(out, "mcap", reader.info) as writer:
        handles, chunks = {}, []
        for record in reader.records():
            if isinstance(record, Connection):
                handles[record.id] = writer.add_connection(record, record.topic)
                filtered = writer.add_connection(record, "/scan_filtered")
            elif isinstance(record, Chunk):
                chunks.append(record.record.data)
                assert writer.copy_chunk(record)
                for message in record.messages():
                    writer.write(filtered, message.log_time, message.publish_time, message.data[:10], message.sequence)
            elif isinstance(record, Extra):
                assert writer.copy_extra(record) is None
    assert handles == {1: 1} and filtered == 0xFFFF  # input ids kept; new ones from the top of the range
    data = out.read_bytes()
    assert len(chunks) > 2 and all(chunk in data for chunk in chunks)  # never recompressed
    _, summary, messages, metadata, attachments = _read(out)
    assert sorted(summary.channels) == [1, 0xFFFF]
    assert [m for m in messages if m[0] == "/scan"] == [
        ("/scan", 1000 + k, 1000 + k, k, bytes([k]) * 60) for k in range(12)
    ]
    assert sum(m[0] == "/scan_filtered" for m in messages) == 12
    assert metadata == [("robot", {"site": "lab"})] and attachments == [("map.pgm", "image/x", 2, 1, b"P5")]
    assert summary.statistics.message_count == 24 and summary.statistics.attachment_count == 1


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_compression_recompresses_copied_chunks_keeping_their_content(tmp_path, compression):
    source = _input(tmp_path / "in.mcap")
    out = tmp_path / "out.mcap"
    with open_reader(str(source)) as reader, open_writer(out, "mcap", reader.info, compression=compression) as writer:
        for record in reader.records():
            if isinstance(record, Connection):
                writer.add_connection(record, record.topic)
            elif isinstance(record, Chunk):
                assert writer.copy_chunk(record)
    _, summary, messages, _, _ = _read(out)
    assert {c.compression for c in summary.chunk_indexes} == {"" if compression == "none" else compression}
    assert messages == [("/scan", 1000 + k, 1000 + k, k, bytes([k]) * 60) for k in range(12)]


def test_what_is_not_its_own_is_not_copied_whole(tmp_path):
    """A chunk of a ROS1 bag (or any record not an MCAP chunk) and a table are refused: the caller copies their
    messages instead."""
    from rosbags.rosbag1 import Writer as Bag1Writer

    bag = tmp_path / "in.bag"
    with Bag1Writer(bag) as writer:
        connection = writer.add_connection("/c", "std_msgs/msg/String", msgdef="string data", md5sum="0" * 32)
        writer.write(connection, 5, b"\x02\x00\x00\x00hi")
    with open_reader(str(bag)) as reader, open_writer(tmp_path / "out.mcap", "mcap", reader.info) as writer:
        chunks = [r for r in reader.records() if isinstance(r, Chunk)]
        assert chunks and not isinstance(chunks[0], McapChunk)
        assert not writer.copy_chunk(chunks[0])


def test_an_exception_inside_aborts_without_a_summary(tmp_path):
    out = tmp_path / "out.mcap"
    with pytest.raises(RuntimeError, match="stop"), open_writer(out, "mcap", SourceInfo("mcap", "in.mcap")) as writer:
        handle = writer.add_connection(_connection(), "/scan")
        writer.write(handle, 1, 1, b"x")
        raise RuntimeError("stop")
    assert writer._raw.closed  # aborted: what is queued dropped, the file closed
    assert not out.read_bytes().endswith(b"\x89MCAP0\r\n")  # no footer: never finished (the caller removes it)
