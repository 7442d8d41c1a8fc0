"""scanbatch's ROS1 bag reader and writer: bags written by rosbags' writer read record by record (connections
from the index, chunks whole with their index data, the summary), and bags scanbatch writes read back with
rosbags' reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recordings import ROS1_STORE
from rosbags.rosbag1 import Reader as Bag1Reader
from rosbags.rosbag1 import Writer as Bag1Writer

from scanbatch.io import Chunk, Connection, RawMessage, SourceInfo, open_reader, open_writer
from scanbatch.io.rosbag1.reader import Bag1Chunk, ConnectionRecord, Rosbag1Reader

STRING = "std_msgs/msg/String"


def _string(text: str) -> bytes:
    return bytes(ROS1_STORE.serialize_ros1(ROS1_STORE.types[STRING](data=text), STRING))


def _bag(path: Path, compression: str = "lz4", chunk_threshold: int = 200) -> Path:
    """/a (10 strings) and /b (latched, 4 strings) in chunks of about 200 bytes."""
    writer = Bag1Writer(path)
    writer.chunk_threshold = chunk_threshold
    if compression != "none":
        writer.set_compression(Bag1Writer.CompressionFormat[compression.upper()])
    with writer:
        a = writer.add_connection("/a", STRING, typestore=ROS1_STORE, callerid="/talker")
        b = writer.add_connection("/b", STRING, typestore=ROS1_STORE, callerid="/latcher", latching=1)
        for k in range(10):
            writer.write(a, 10**9 + k * 10**8, _string(f"a{k}"))
            if k % 3 == 0:
                writer.write(b, 10**9 + k * 10**8 + 5, _string(f"b{k}"))
    return path


def _messages(records) -> list[RawMessage]:
    out: list[RawMessage] = []
    for record in records:
        if isinstance(record, RawMessage):
            out.append(record)
        elif isinstance(record, Chunk):
            out += record.messages()
    return out


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_the_reader_gives_connections_from_the_index_then_whole_chunks(tmp_path, compression):
    path = _bag(tmp_path / "a.bag", compression)
    with open_reader(str(path)) as reader:
        assert isinstance(reader, Rosbag1Reader)
        records = list(reader.records())
        info = reader.info
    assert (info.family, info.profile, info.compression) == (
        "rosbag1",
        "ros1",
        "" if compression == "none" else compression,
    )
    assert info.connections_first and info.message_count == 14 and not reader.damage.notes
    connections = [r for r in records if isinstance(r, Connection)]
    assert records[:2] == connections and all(isinstance(r, Bag1Chunk) for r in records[2:])
    a, b = connections
    assert (a.topic, a.msgtype, a.encoding, a.schema_encoding) == ("/a", "std_msgs/String", "ros1", "ros1msg")
    assert a.digest == "992ce8a1687cec8c8bd883ec73ca41d1" and a.msgdef.strip() == "string data"
    assert dict(a.metadata) == {"callerid": "/talker"} and dict(b.metadata) == {"callerid": "/latcher", "latching": "1"}
    assert isinstance(a.native, ConnectionRecord) and (a.native.conn, a.native.topic) == (a.id, "/a")
    messages = _messages(records)
    assert [(m.log_time, m.data) for m in messages if m.connection.topic == "/a"] == [
        (10**9 + k * 10**8, _string(f"a{k}")) for k in range(10)
    ]
    assert [m.data for m in messages if m.connection.topic == "/b"] == [_string(f"b{k}") for k in (0, 3, 6, 9)]
    chunks = [r for r in records if isinstance(r, Bag1Chunk)]
    assert len(chunks) > 1 and sum(c.message_count for c in chunks) == 14
    assert all(c.compression == compression for c in chunks)
    for chunk in chunks:
        only_b = chunk.messages_of({b.id})
        assert [m.connection.id for m in only_b] == [b.id] * len(only_b)


def test_the_summary_counts_and_first_messages_from_the_index(tmp_path):
    path = _bag(tmp_path / "a.bag")
    with open_reader(str(path)) as reader:
        summary = reader.summary()
        assert summary is not None
        counts = {topic: (c.messages, c.first_ns, c.last_ns) for topic, c in summary.counts.items()}
        assert counts == {"/a": (10, 10**9, 10**9 + 9 * 10**8), "/b": (4, 10**9 + 5, 10**9 + 9 * 10**8 + 5)}
        first = summary.first_message("/b")
        assert first is not None and (first.log_time, first.data) == (10**9 + 5, _string("b0"))
        assert len(_messages(reader.records())) == 14  # the records are still there to read


def test_a_bag_without_its_index_is_read_chunk_by_chunk(tmp_path):
    path = _bag(tmp_path / "a.bag")
    data = bytearray(path.read_bytes())
    with open_reader(str(path)) as reader:
        index_pos = reader._index_pos
    data[data.index(b"index_pos=") + 10 : data.index(b"index_pos=") + 18] = bytes(
        8
    )  # as an unclosed recorder leaves it
    unindexed = tmp_path / "active.bag"
    unindexed.write_bytes(bytes(data[:index_pos]))
    with open_reader(str(unindexed)) as reader:
        assert reader.summary() is None
        messages = _messages(reader.records())
        assert reader.damage.notes == ["the bag is not indexed (a recording that was not closed); read chunk by chunk"]
        assert not reader.damage.lost
    assert len(messages) == 14


def _copy(source: Path, out: Path, compression: str | None = None, filtered: bool = True) -> None:
    with (
        open_reader(str(source)) as reader,
        open_writer(out, "rosbag1", reader.info, compression=compression) as writer,
    ):
        handles, twins = {}, {}
        for record in reader.records():
            if isinstance(record, Connection):
                handles[record.id] = writer.add_connection(record, record.topic)
                if filtered:
                    twins[record.id] = writer.add_connection(record, record.topic + "_copy")
            elif isinstance(record, Chunk):
                messages = record.messages()
                assert writer.copy_chunk(record)
                for message in messages if filtered else []:
                    writer.write(twins[message.connection.id], message.log_time, message.log_time, message.data)


def _read_back(path: Path) -> list[tuple]:
    with Bag1Reader(path) as reader:
        return [
            (c.topic, c.msgtype, c.digest, c.ext.callerid, c.ext.latching, t, bytes(d)) for c, t, d in reader.messages()
        ]


def test_copied_chunks_keep_their_bytes_and_new_connections_their_headers(tmp_path):
    source = _bag(tmp_path / "in.bag", "bz2")
    out = tmp_path / "out.bag"
    _copy(source, out)
    with open_reader(str(source)) as reader:
        stored = [c.data for c in reader.records() if isinstance(c, Bag1Chunk)]
    assert all(chunk in out.read_bytes() for chunk in stored)  # bz2 chunks copied byte for byte
    back = _read_back(out)
    originals = [m for m in _read_back(source)]
    assert [m for m in back if not m[0].endswith("_copy")] == originals
    copies = [m for m in back if m[0].endswith("_copy")]
    assert [(m[0], *m[1:]) for m in copies] == [(m[0] + "_copy", *m[1:]) for m in originals]  # type, md5, callerid


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_compression_of_the_output(tmp_path, compression):
    source = _bag(tmp_path / "in.bag", "bz2")
    out = tmp_path / "out.bag"
    _copy(source, out, compression, filtered=False)
    with open_reader(str(out)) as reader:
        chunks = [r for r in reader.records() if isinstance(r, Bag1Chunk)]
    assert {c.compression for c in chunks} == {compression}
    assert _read_back(out) == _read_back(source)


def test_messages_of_another_family_are_lz4_chunks_with_a_computed_md5sum(tmp_path):
    """A ros1 MCAP channel without an md5sum: computed from its definition; lz4 chunks as rosbag record --lz4."""
    like = Connection(1, "/a", "std_msgs/String", "ros1", "string data", "ros1msg", metadata={"callerid": "/x"})
    payloads = np.arange(12, dtype=np.uint8).reshape(3, 4)  # three payloads of 4 bytes
    out = tmp_path / "out.bag"
    with open_writer(out, "rosbag1", SourceInfo(family="mcap", path="in.mcap", profile="ros1")) as writer:
        handle = writer.add_connection(like, "/a")
        writer.write(handle, 5, 5, _string("one"))
        writer.write_block(handle, [RawMessage(like, 6 + k, 6 + k, b"") for k in range(3)], payloads)
    with open_reader(str(out)) as reader:
        assert {r.compression for r in reader.records() if isinstance(r, Bag1Chunk)} == {"lz4"}
    back = _read_back(out)
    assert [(m[0], m[1], m[2], m[3]) for m in back] == [
        ("/a", "std_msgs/msg/String", "992ce8a1687cec8c8bd883ec73ca41d1", "/x")
    ] * 4
    assert [(m[5], m[6]) for m in back] == [(5, _string("one"))] + [(6 + k, payloads[k].tobytes()) for k in range(3)]


def test_an_exception_inside_aborts_the_writer(tmp_path):
    out = tmp_path / "out.bag"
    with pytest.raises(RuntimeError), open_writer(out, "rosbag1", SourceInfo("rosbag1", "in.bag")) as writer:
        like = Connection(1, "/a", "std_msgs/String", "ros1", "string data", "ros1msg", digest="0" * 32)
        writer.write(writer.add_connection(like, "/a"), 1, 1, b"x")
        raise RuntimeError("stop")
    assert writer._file.closed
    with pytest.raises(Exception):  # noqa: B017 - no index: not a finished bag
        _read_back(out)
