"""scanbatch's MCAP reader on files written by the mcap library's own writer: the records in file order, their
values, chunks whole with their indexes, the summary, and a stream."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from scanbatch.io import Chunk, Connection, Extra, RawMessage, Table, open_reader
from scanbatch.io.mcap.reader import McapChunk, McapNative, McapReader

SCAN = "sensor_msgs/msg/LaserScan"


def _write(path: Path, chunk_size: int = 200, summary: bool = True, compression=CompressionType.ZSTD) -> Path:
    """/scan (8 messages of 50 bytes) and /chatter (3 messages), a metadata record and an attachment."""
    with path.open("wb") as stream:
        writer = McapWriter(
            stream,
            chunk_size=chunk_size,
            compression=compression,
            use_summary_offsets=summary,
            use_chunking=True,
            repeat_channels=summary,
            repeat_schemas=summary,
            use_statistics=summary,
            index_types=IndexType.ALL if summary else IndexType(0),
        )
        writer.start(profile="ros2", library="tests")
        scan_schema = writer.register_schema(SCAN, "ros2msg", b"std_msgs/Header header\nfloat32[] ranges")
        text_schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        scan = writer.register_channel("/scan", "cdr", scan_schema, {"offered_qos_profiles": "- depth: 1"})
        chatter = writer.register_channel("/chatter", "cdr", text_schema, {})
        for k in range(8):
            writer.add_message(scan, 1000 + 10 * k, bytes([k]) * 50, 2000 + k, sequence=k)
            if k % 3 == 0:
                writer.add_message(chatter, 1005 + 10 * k, b"hello %d" % k, 1005 + 10 * k, sequence=100 + k)
        writer.add_metadata("robot", {"site": "lab"})
        writer.add_attachment(create_time=5, log_time=6, name="calib.yaml", media_type="text/yaml", data=b"a: 1\n")
        writer.finish()
    return path


def _messages(records) -> list[RawMessage]:
    out = []
    for record in records:
        if isinstance(record, RawMessage):
            out.append(record)
        elif isinstance(record, Chunk):
            out += record.messages()
    return out


def test_connections_come_first_from_the_summary_with_their_channels_and_schemas(tmp_path):
    path = _write(tmp_path / "a.mcap")
    with open_reader(str(path)) as reader:
        assert isinstance(reader, McapReader)
        records = list(reader.records())
        info = reader.info
    assert (info.family, info.profile, info.compression, info.chunk_compression) == ("mcap", "ros2", "zstd", "zstd")
    assert info.connections_first and info.mcap_channels and info.message_count == 11
    assert info.channel_ids == {1, 2} and info.schema_ids == {1, 2}
    connections = [r for r in records if isinstance(r, Connection)]
    assert records[: len(connections)] == connections  # every connection before anything else
    scan, chatter = sorted(connections, key=lambda c: c.topic != "/scan")
    assert (scan.id, scan.topic, scan.msgtype, scan.encoding, scan.schema_encoding) == (
        1,
        "/scan",
        SCAN,
        "cdr",
        "ros2msg",
    )
    assert scan.msgdef == "std_msgs/Header header\nfloat32[] ranges" and scan.is_laserscan and not chatter.is_laserscan
    assert dict(scan.metadata) == {"offered_qos_profiles": "- depth: 1"}
    assert isinstance(scan.native, McapNative) and scan.native.channel.id == 1 and scan.native.schema.id == 1
    assert not any(isinstance(r, Table) for r in records)


def test_chunks_come_whole_and_give_their_messages_exactly(tmp_path):
    path = _write(tmp_path / "a.mcap")
    with open_reader(str(path)) as reader:
        records = list(reader.records())
    chunks = [r for r in records if isinstance(r, McapChunk)]
    assert len(chunks) > 2 and not any(isinstance(r, RawMessage) for r in records)
    assert sum(c.message_count for c in chunks) == 11
    messages = _messages(records)
    scans = [m for m in messages if m.connection.topic == "/scan"]
    assert [(m.log_time, m.publish_time, m.sequence, m.data) for m in scans] == [
        (1000 + 10 * k, 2000 + k, k, bytes([k]) * 50) for k in range(8)
    ]
    chatter = [(m.log_time, m.data) for m in messages if m.connection.topic == "/chatter"]
    assert chatter == [(1005, b"hello 0"), (1035, b"hello 3"), (1065, b"hello 6")]
    for chunk in chunks:  # through the index: only the channels asked for, in file order
        assert [m.connection.id for m in chunk.messages_of({2})] == [2] * sum(
            1 for m in chunk.messages() if m.connection.id == 2
        )
        assert chunk.channel_ids == {m.connection.id for m in chunk.messages()}
        chunk.validate()
        chunk.release()
        assert chunk.size == len(chunk.record.data)


def test_metadata_records_and_attachments_are_extras_by_name(tmp_path):
    path = _write(tmp_path / "a.mcap")
    with open_reader(str(path)) as reader:
        extras = [r for r in reader.records() if isinstance(r, Extra)]
    assert [(e.family, e.kind, e.name) for e in extras] == [
        ("mcap", "metadata", "robot"),
        ("mcap", "attachment", "calib.yaml"),
    ]
    assert extras[0].native.metadata == {"site": "lab"} and extras[1].native.data == b"a: 1\n"


def test_the_summary_counts_and_first_messages_without_reading_the_chunks(tmp_path):
    path = _write(tmp_path / "a.mcap")
    with open_reader(str(path)) as reader:
        summary = reader.summary()
        assert summary is not None
        counts = {topic: (c.messages, c.first_ns, c.last_ns) for topic, c in summary.counts.items()}
        assert counts == {"/scan": (8, 1000, 1070), "/chatter": (3, 1005, 1065)}
        assert sorted(c.topic for c in summary.connections) == ["/chatter", "/scan"]
        first = summary.first_message("/scan")
        assert first is not None and (first.log_time, first.sequence, first.data) == (1000, 0, bytes(50))
        assert summary.first_message("/nothing") is None
        messages = _messages(reader.records())  # the reader still reads every record afterwards
    assert len(messages) == 11


def test_a_file_without_summary_is_read_as_a_stream_and_has_no_summary(tmp_path):
    path = _write(tmp_path / "a.mcap", summary=False)
    with open_reader(str(path)) as reader:
        assert reader.summary() is None and not reader.info.connections_first
        records = list(reader.records())
    assert len(_messages(records)) == 11
    first_chunk = next(i for i, r in enumerate(records) if isinstance(r, Chunk))
    assert {r.topic for r in records[:first_chunk] if isinstance(r, Connection)} <= {"/scan", "/chatter"}


def test_a_pipe_is_read_once_without_seeking(tmp_path):
    data = _write(tmp_path / "a.mcap").read_bytes()

    class Pipe(io.BufferedReader):
        def seekable(self) -> bool:
            return False

    reader = McapReader(Pipe(io.BytesIO(data)), "-")
    with reader:
        messages = _messages(reader.records())
        assert reader.summary() is None
    assert len(messages) == 11 and not reader.damage.notes


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4])
def test_chunk_compressions(tmp_path, compression):
    path = _write(tmp_path / "a.mcap", compression=compression)
    with open_reader(str(path)) as reader:
        messages = _messages(reader.records())
        expected = "" if compression == CompressionType.NONE else "lz4"
        assert reader.info.compression == expected
    assert len(messages) == 11


def test_a_cut_file_keeps_what_is_whole_and_says_what_is_lost(tmp_path):
    path = _write(tmp_path / "a.mcap")
    with path.open("rb") as stream:
        last = max(c.chunk_start_offset for c in make_reader(stream).get_summary().chunk_indexes)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: last + 20])  # inside the last chunk
    with open_reader(str(cut)) as reader:
        messages = _messages(reader.records())
        assert reader.damage.lost and any("cut off" in note for note in reader.damage.notes)
    assert 0 < len(messages) < 11
    assert [m.data for m in messages if m.connection.topic == "/scan"] == [
        bytes([k]) * 50 for k in range(len([m for m in messages if m.connection.topic == "/scan"]))
    ]
