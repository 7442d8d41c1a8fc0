"""ROS 2 bags in mcap storage, read and written as MCAP: uncompressed bags' chunks whole, bags rosbag2 compressed
per file or per message read with their messages decompressed, and the bag scanbatch writes (its file, its
``rosbag2`` metadata record and metadata.yaml) read back with rosbags and mcap."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from recordings import ROS2_STORE, _qos
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import Writer as Bag2Writer

from scanbatch.io import Chunk, Connection, Extra, RawMessage, SourceInfo, open_reader, open_writer
from scanbatch.io.mcap.reader import McapChunk, McapNative
from scanbatch.io.rosbag2.mcap_storage import McapBagReader, Rosbag2McapWriter

STRING = "std_msgs/msg/String"


def _string(text: str) -> bytes:
    return bytes(ROS2_STORE.serialize_cdr(ROS2_STORE.types[STRING](data=text), STRING))


def _bag(path: Path, mode: str = "") -> Path:
    writer = Bag2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if mode:
        writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    with writer:
        a = writer.add_connection("/a", STRING, typestore=ROS2_STORE, offered_qos_profiles=[_qos(False)])
        for k in range(5):
            writer.write(a, 100 + k, _string(f"a{k}"))
    return path


def _read(bag: Path) -> tuple[list, McapBagReader]:
    with open_reader(str(bag)) as reader:
        assert isinstance(reader, McapBagReader)
        records = list(reader.records())
    return records, reader


def _messages(records) -> list[tuple[str, int, bytes]]:
    out = []
    for record in records:
        for message in (
            record.messages() if isinstance(record, Chunk) else [record] if isinstance(record, RawMessage) else []
        ):
            out.append((message.connection.topic, message.log_time, message.data))
    return out


EXPECTED = [("/a", 100 + k, _string(f"a{k}")) for k in range(5)]


def test_an_uncompressed_bag_comes_as_its_file_s_chunks(tmp_path):
    records, reader = _read(_bag(tmp_path / "in"))
    info = reader.info
    assert (info.family, info.storage, info.profile, info.compression_mode, info.mcap_channels) == (
        "rosbag2",
        "mcap",
        "ros2",
        "",
        True,
    )
    (connection,) = [r for r in records if isinstance(r, Connection)]
    assert isinstance(connection.native, McapNative) and connection.native.channel.topic == "/a"
    assert any(isinstance(r, McapChunk) for r in records) and _messages(records) == EXPECTED
    assert [e.name for e in records if isinstance(e, Extra)] == ["rosbag2"]  # rosbag2's description of the bag


@pytest.mark.parametrize("mode", ["file", "message"])
def test_compressed_bags_give_their_messages_decompressed(tmp_path, mode):
    records, reader = _read(_bag(tmp_path / "in", mode))
    assert (reader.info.compression, reader.info.compression_mode) == ("zstd", mode)
    assert _messages(records) == EXPECTED and not reader.damage.notes
    if mode == "message":  # chunks hold compressed payloads: never passed on whole
        assert not any(isinstance(r, Chunk) for r in records)
    else:
        assert reader._unpacked is not None and not Path(reader._unpacked.name).exists()  # removed on close


def test_a_message_that_does_not_decompress_is_left_out_with_a_word(tmp_path):
    """Written as rosbag2's message mode does, with one payload stored uncompressed."""
    source = SourceInfo(family="rosbag2", path="in", profile="ros2", compression="zstd", compression_mode="message")
    like = Connection(-1, "/a", STRING, "cdr", "string data", "ros2msg", metadata={"offered_qos_profiles": ""})
    out = tmp_path / "out"
    with open_writer(out, "rosbag2", source) as writer:
        assert isinstance(writer, Rosbag2McapWriter)
        handle = writer.add_connection(like, "/a")
        writer.write(handle, 10, 10, _string("m0"))
        writer._mcap.write(handle, 11, 11, b"not zstd at all")  # past the writer's per-message compression
        writer.write(handle, 12, 12, _string("m2"))
    records, reader = _read(out)
    assert _messages(records) == [("/a", 10, _string("m0")), ("/a", 12, _string("m2"))]
    assert reader.damage.lost and "1 messages on /a do not decompress within their allowance" in reader.damage.notes[0]


def test_the_summary_checks_metadata_yaml_s_count(tmp_path):
    bag = _bag(tmp_path / "in")
    path = bag / "metadata.yaml"
    document = yaml.safe_load(path.read_text())
    document["rosbag2_bagfile_information"]["message_count"] = 9
    path.write_text(yaml.safe_dump(document))
    with open_reader(str(bag)) as reader:
        summary = reader.summary()
        assert summary is not None and summary.counts["/a"].messages == 5
        assert reader.damage.notes == [
            "metadata.yaml's message counts count 9 messages, but 5 could be read; 4 messages are lost"
        ]


@pytest.mark.parametrize("compression", [None, "zstd"])
def test_the_bag_scanbatch_writes(tmp_path, compression):
    source = SourceInfo(family="mcap", path="in.mcap", profile="ros2", custom_data={"k": "v"})
    like = Connection(-1, "/a", STRING, "cdr", "string data\n", "ros2msg", metadata={"offered_qos_profiles": ""})
    out = tmp_path / "out"
    with open_writer(out, "rosbag2", source, compression=compression) as writer:
        assert isinstance(writer, Rosbag2McapWriter)
        handle = writer.add_connection(like, "/a")
        for k in range(5):
            writer.write(handle, 100 + k, 100 + k, _string(f"a{k}"))
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "out_0.mcap"]
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["storage_identifier"], info["message_count"], info["custom_data"]) == ("mcap", 5, {"k": "v"})
    assert (info["compression_format"], info["compression_mode"]) == ("", "")  # zstd: the chunks, mcap's own
    with (out / "out_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        chunks = {c.compression for c in reader.get_summary().chunk_indexes}
    assert yaml.safe_load(record.metadata["serialized_metadata"]) == info
    assert chunks == {"zstd"}
    with Bag2Reader(out) as bag:
        assert [(c.topic, t, bytes(d)) for c, t, d in bag.messages()] == EXPECTED
