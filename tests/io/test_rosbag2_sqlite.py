"""scanbatch's own sqlite3 storage reader and writer for ROS 2 bags: bags written by rosbags read table by table
(connections from the topics and message_definitions tables, one SqliteTable for a one-file bag, messages in
timestamp order otherwise), and bags scanbatch writes read back with rosbags' reader and with sqlite3 itself."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
import zstandard
from recordings import ROS2_STORE, _qos
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import Writer as Bag2Writer

from scanbatch.io import Connection, RawMessage, SourceInfo, Table, open_reader, open_writer
from scanbatch.io.rosbag2.sqlite_reader import SqliteBagReader, SqliteTable, SqliteTopic
from scanbatch.io.rosbag2.sqlite_writer import Sqlite3BagWriter

STRING = "std_msgs/msg/String"


def _string(text: str) -> bytes:
    return bytes(ROS2_STORE.serialize_cdr(ROS2_STORE.types[STRING](data=text), STRING))


def _bag(path: Path, mode: str = "") -> Path:
    """/a (6 strings, reliable) and /b (3 strings, transient local), written by rosbags."""
    writer = Bag2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
    if mode:
        writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    writer.set_custom_data("site", "lab")
    with writer:
        a = writer.add_connection("/a", STRING, typestore=ROS2_STORE, offered_qos_profiles=[_qos(False)])
        b = writer.add_connection("/b", STRING, typestore=ROS2_STORE, offered_qos_profiles=[_qos(True)])
        for k in range(6):
            writer.write(a, 100 + 10 * k, _string(f"a{k}"))
            if k % 2:
                writer.write(b, 105 + 10 * k, _string(f"b{k}"))
    return path


def _rows(db: Path) -> list[tuple]:
    with sqlite3.connect(f"file:{db}?immutable=1", uri=True) as conn:
        return conn.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY id").fetchall()


def _topics(db: Path) -> list[tuple]:
    with sqlite3.connect(f"file:{db}?immutable=1", uri=True) as conn:
        return conn.execute("SELECT * FROM topics ORDER BY id").fetchall()


def _messages(records) -> list[RawMessage]:
    out: list[RawMessage] = []
    for record in records:
        if isinstance(record, RawMessage):
            out.append(record)
        elif isinstance(record, Table):
            out += record.messages()
    return out


# -- reading ----------------------------------------------------------------------------------------------


def test_a_one_file_bag_is_its_connections_then_one_table(tmp_path):
    bag = _bag(tmp_path / "in")
    db = next(bag.glob("*.db3"))
    with open_reader(str(bag)) as reader:
        assert isinstance(reader, SqliteBagReader)
        records = list(reader.records())
        info = reader.info
        messages = _messages(records)
    assert (info.family, info.storage, info.profile, info.compression_mode) == ("rosbag2", "sqlite3", "ros2", "")
    assert info.message_count == 9 and info.custom_data == {"site": "lab"} and info.connections_first
    *connections, table = records
    assert all(isinstance(c, Connection) for c in connections) and isinstance(table, SqliteTable)
    stored = _topics(db)
    for connection, (topic_id, name, msgtype, fmt, qos, type_hash) in zip(connections, stored, strict=True):
        assert (connection.id, connection.topic, connection.msgtype, connection.encoding) == (
            topic_id,
            name,
            msgtype,
            fmt,
        )
        assert dict(connection.metadata) == {"offered_qos_profiles": qos, "topic_type_hash": type_hash}  # as stored
        assert connection.digest == type_hash and type_hash.startswith("RIHS01_")
        assert (connection.msgdef, connection.schema_encoding) == ("string data\n", "ros2msg")
        assert connection.native == SqliteTopic(db, topic_id, name, msgtype, fmt, qos, type_hash)
    assert table.counts == {1: 6, 2: 3} and table.message_count == 9 and table.channel_ids == {1, 2}
    assert sorted(table.spans) == [(1, 6, 100, 150), (2, 3, 115, 155)]
    rows = {(topic_id, t, bytes(data)) for _, topic_id, t, data in _rows(db)}
    assert {(m.connection.id, m.log_time, m.data) for m in messages} == rows
    assert [m.log_time for m in messages] == sorted(m.log_time for m in messages)  # timestamp order
    assert [m.data for m in table.messages_of({2})] == [_string(f"b{k}") for k in (1, 3, 5)]


def test_split_files_are_read_message_by_message_and_their_topics_merged(tmp_path):
    bag = _bag(tmp_path / "in")
    first = next(bag.glob("*.db3"))
    second = first.with_name("in_1.db3")
    shutil.copyfile(first, second)
    with sqlite3.connect(second) as conn:  # the second file numbers its topics the other way round
        conn.execute("UPDATE topics SET id = 12 WHERE id = 1")
        conn.execute("UPDATE topics SET id = 11 WHERE id = 2")
        conn.execute("UPDATE messages SET topic_id = 13 - topic_id, timestamp = timestamp + 1000")
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"].append(second.name)
    meta_path.write_text(yaml.safe_dump(meta))
    with open_reader(str(bag)) as reader:
        records = list(reader.records())
    connections = [r for r in records if isinstance(r, Connection)]
    assert [c.topic for c in connections] == ["/a", "/b"] and not any(isinstance(r, Table) for r in records)
    messages = [r for r in records if isinstance(r, RawMessage)]
    assert len(messages) == 18
    later = [(m.connection.topic, m.log_time - 1000, m.data) for m in messages[9:]]
    assert later == [(m.connection.topic, m.log_time, m.data) for m in messages[:9]]


def test_a_lone_database_is_read_on_its_own(tmp_path):
    bag = _bag(tmp_path / "in")
    lone = tmp_path / "run.db3"
    shutil.copyfile(next(bag.glob("*.db3")), lone)
    with open_reader(str(lone)) as reader:
        messages = _messages(reader.records())
        assert reader.info.message_count == 9 and reader.info.custom_data == {} and not reader.damage.notes
    assert len(messages) == 9


@pytest.mark.parametrize("mode", ["message", "file"])
def test_compressed_bags_give_their_messages_decompressed(tmp_path, mode):
    with open_reader(str(_bag(tmp_path / "plain"))) as reader:
        plain = _messages(reader.records())
    bag = _bag(tmp_path / "in", mode)
    with open_reader(str(bag)) as reader:
        assert (reader.info.compression, reader.info.compression_mode) == ("zstd", mode)
        records = list(reader.records())
        unpacked = reader._unpacked
    assert not any(isinstance(r, Table) for r in records)
    assert [(m.connection.topic, m.log_time, m.data) for m in _messages(records)] == [
        (m.connection.topic, m.log_time, m.data) for m in plain
    ]
    if mode == "file":
        assert unpacked is not None and not Path(unpacked.name).exists()  # removed on close


def test_the_summary_from_one_query_per_file(tmp_path):
    bag = _bag(tmp_path / "in")
    with open_reader(str(bag)) as reader:
        summary = reader.summary()
        assert summary is not None
        counts = {topic: (c.messages, c.first_ns, c.last_ns) for topic, c in summary.counts.items()}
        assert counts == {"/a": (6, 100, 150), "/b": (3, 115, 155)}
        first = summary.first_message("/b")
        assert first is not None and (first.log_time, first.data) == (115, _string("b1"))
        assert not reader.damage.notes


def test_what_metadata_yaml_does_not_list_and_rows_of_no_topic_are_named(tmp_path):
    bag = _bag(tmp_path / "in")
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    info["topics_with_message_count"] = [
        t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == "/a"
    ]
    meta_path.write_text(yaml.safe_dump(meta))
    with sqlite3.connect(next(bag.glob("*.db3"))) as conn:
        conn.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (9, 500, x'00')")
    with open_reader(str(bag)) as reader:
        messages = _messages(reader.records())
        notes = reader.damage.notes
        assert reader.damage.lost
    assert len(messages) == 9 and {m.connection.topic for m in messages} == {"/a", "/b"}
    assert any(n.startswith("metadata.yaml does not list /b, which have messages; they were read") for n in notes)
    assert any("1 messages name topic id 9, which its topics table does not hold" in n for n in notes)


# -- writing ----------------------------------------------------------------------------------------------


QOS = """- history: 1
  depth: 7
  reliability: 1
  durability: 2
  deadline:
    sec: 0
    nsec: 0
  lifespan:
    sec: 0
    nsec: 0
  liveliness: 1
  liveliness_lease_duration:
    sec: 0
    nsec: 0
  avoid_ros_namespace_conventions: false"""  # rosbag2's text of metadata version 8


def _like(topic: str, qos: str = QOS, type_hash: str = "RIHS01_" + "ab" * 32) -> Connection:
    metadata = {"offered_qos_profiles": qos, "topic_type_hash": type_hash}
    return Connection(-1, topic, STRING, "cdr", "string data", "ros2msg", type_hash, metadata)


def _write(out: Path, compression: str | None = None, source: SourceInfo | None = None, qos_of_b: str = QOS) -> None:
    source = source or SourceInfo(family="mcap", path="in.mcap", profile="ros2", custom_data={"robot": "r2"})
    with open_writer(out, "rosbag2", source, storage="sqlite3", compression=compression) as writer:
        assert isinstance(writer, Sqlite3BagWriter)
        a = writer.add_connection(_like("/a"), "/a_filtered")
        b = writer.add_connection(_like("/b", qos=qos_of_b), "/b_filtered")
        writer.add_connection(_like("/c"), "/c_filtered")  # nothing written on it
        writer.write(a, 100, 100, _string("one"))
        payloads = np.frombuffer(b"".join(_string(f"r{k}") for k in range(3)), np.uint8).reshape(3, -1)
        writer.write_block(b, [RawMessage(_like("/b"), 200 + k, 200 + k, b"") for k in range(3)], payloads)


def test_the_database_and_metadata_yaml_scanbatch_writes(tmp_path):
    out = tmp_path / "out"
    _write(out)
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "out_0.db3"]
    db = out / "out_0.db3"
    with sqlite3.connect(f"file:{db}?immutable=1", uri=True) as conn:
        assert conn.execute("SELECT * FROM schema").fetchall() == [(4, "scanbatch")]
        assert conn.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
        ).fetchall() == [(STRING, "ros2msg", "string data")]
        stored_meta = yaml.safe_load(conn.execute("SELECT metadata FROM metadata").fetchone()[0])
    hash_ = "RIHS01_" + "ab" * 32
    assert _topics(db) == [
        (1, "/a_filtered", STRING, "cdr", QOS, hash_),  # the QoS text byte for byte
        (2, "/b_filtered", STRING, "cdr", QOS, hash_),
        (3, "/c_filtered", STRING, "cdr", QOS, hash_),
    ]
    assert [(topic_id, t, bytes(d)) for _, topic_id, t, d in _rows(db)] == [(1, 100, _string("one"))] + [
        (2, 200 + k, _string(f"r{k}")) for k in range(3)
    ]
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert stored_meta == info
    assert (info["version"], info["storage_identifier"], info["message_count"]) == (9, "sqlite3", 4)
    assert info["relative_file_paths"] == ["out_0.db3"] and info["files"][0]["message_count"] == 4
    assert (info["starting_time"]["nanoseconds_since_epoch"], info["duration"]["nanoseconds"]) == (100, 102)
    assert (info["compression_format"], info["compression_mode"], info["custom_data"]) == ("", "", {"robot": "r2"})
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/a_filtered": 1, "/b_filtered": 3, "/c_filtered": 0}
    with Bag2Reader(out) as reader:  # rosbags reads it: the QoS it parses from metadata.yaml, every message
        (qos,) = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}["/a_filtered"]
        assert (qos.history.name, qos.depth, qos.reliability.name, qos.durability.name) == (
            "KEEP_LAST",
            7,
            "RELIABLE",
            "VOLATILE",
        )
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == [("/a_filtered", 100, _string("one"))] + [
            ("/b_filtered", 200 + k, _string(f"r{k}")) for k in range(3)
        ]


def test_a_malformed_qos_text_is_stored_as_it_is_and_listed_without_profiles(tmp_path):
    out = tmp_path / "out"
    _write(out, qos_of_b="garbage: [")
    assert _topics(out / "out_0.db3")[1][4] == "garbage: ["  # never parsed
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    profiles = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in info["topics_with_message_count"]
    }
    assert profiles["/b_filtered"] == [] and profiles["/a_filtered"][0]["history"] == "keep_last"


@pytest.mark.parametrize("mode", ["message", "file"])
def test_compressed_output(tmp_path, mode):
    out = tmp_path / "out"
    source = SourceInfo(family="rosbag2", path="in", profile="ros2", compression="zstd", compression_mode=mode)
    _write(out, source=source)  # like the input
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["compression_format"], info["compression_mode"]) == ("zstd", mode)
    if mode == "file":
        assert info["relative_file_paths"] == ["out_0.db3.zstd"] and not (out / "out_0.db3").exists()
    else:
        rows = _rows(out / "out_0.db3")
        assert zstandard.ZstdDecompressor().decompress(rows[0][3]) == _string("one")
    with Bag2Reader(out) as reader:
        assert [bytes(d) for _, _, d in reader.messages()][:1] == [_string("one")]


def test_compression_none_and_zstd(tmp_path):
    source = SourceInfo(family="rosbag2", path="in", profile="ros2", compression="zstd", compression_mode="file")
    _write(tmp_path / "plain", compression="none", source=source)
    assert (
        yaml.safe_load((tmp_path / "plain" / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
            "compression_mode"
        ]
        == ""
    )
    _write(tmp_path / "zstd", compression="zstd")  # sqlite3 storage: message by message
    assert (
        yaml.safe_load((tmp_path / "zstd" / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
            "compression_mode"
        ]
        == "message"
    )


def _filter_like_the_job(bag: Path, out: Path) -> None:
    """Copy a bag's topics and its table, then add one new topic (what the job does)."""
    with open_reader(str(bag)) as reader, open_writer(out, "rosbag2", reader.info, storage="sqlite3") as writer:
        filtered = {}
        for record in reader.records():
            if isinstance(record, Connection):
                writer.add_connection(record, record.topic)
                filtered[record.id] = writer.add_connection(record, record.topic + "_filtered")
            elif isinstance(record, Table):
                assert writer.copy_table(record)
                for message in record.messages_of({1}):
                    writer.write(filtered[1], message.log_time, message.log_time, message.data)


def test_a_table_becomes_the_output_database_by_a_file_copy(tmp_path):
    bag = _bag(tmp_path / "in")
    out = tmp_path / "out"
    _filter_like_the_job(bag, out)
    rows_in, rows_out = _rows(next(bag.glob("*.db3"))), _rows(out / "out_0.db3")
    assert rows_out[: len(rows_in)] == rows_in  # the same rows, row ids and topic ids
    assert [(topic_id, data) for _, topic_id, _, data in rows_out[len(rows_in) :]] == [
        (3, _string(f"a{k}")) for k in range(6)
    ]
    # the input's topics keep their ids; the new ones come after them, in the order they were first needed
    assert [t[:2] for t in _topics(out / "out_0.db3")] == [(1, "/a"), (2, "/b"), (3, "/a_filtered"), (4, "/b_filtered")]
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 15 and info["custom_data"] == {"site": "lab"}


def test_a_table_with_a_write_ahead_log_is_copied_inside_sqlite(tmp_path):
    bag = _bag(tmp_path / "in")
    db = next(bag.glob("*.db3"))
    recorder = sqlite3.connect(db)
    try:
        recorder.execute("PRAGMA journal_mode=WAL")
        recorder.execute("PRAGMA wal_autocheckpoint=0")
        recorder.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (2, 999, ?)", (_string("late"),))
        recorder.commit()
        beside = sorted(p.name for p in bag.iterdir())
        out = tmp_path / "out"
        _filter_like_the_job(bag, out)
        assert sorted(p.name for p in bag.iterdir()) == beside  # nothing written beside the input
    finally:
        recorder.close()
    rows = [(topic_id, t, bytes(d)) for _, topic_id, t, d in _rows(out / "out_0.db3")]
    assert (2, 999, _string("late")) in rows and len(rows) == 10 + 6


def test_an_exception_inside_aborts_the_writer(tmp_path):
    out = tmp_path / "out"
    with (
        pytest.raises(RuntimeError),
        open_writer(out, "rosbag2", SourceInfo("mcap", "in"), storage="sqlite3") as writer,
    ):
        writer.write(writer.add_connection(_like("/a"), "/a_f"), 1, 1, b"x" * 10)
        writer._send()
        raise RuntimeError("stop")
    assert not (out / "metadata.yaml").exists()
    assert writer._database.conn is None
