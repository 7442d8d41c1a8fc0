"""A ROS 2 bag's metadata.yaml: what scanbatch reads of rosbag2's own (versions 4 to 8) and of rosbags' (9), what
makes it unusable (then the storage files are read on their own), and the QoS profiles it writes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from conftest import DATA
from recordings import ROS2_STORE, _qos
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer

from scanbatch.io import SourceInfo, open_reader
from scanbatch.io.rosbag2.metadata import MetadataError, compression_mode, qos_list, read_metadata

BAGS = DATA / "rosbag2"


@pytest.mark.parametrize(
    ("name", "storage", "files", "count"),
    [
        ("rosbag2_py-sqlite3-talker", "sqlite3", ["talker.db3"], 20),  # version 4
        ("rosbag2_py-mcap-convert_a", "mcap", ["rewriter_a_0.mcap"], 150),  # 5
        ("rosbag2_py-sqlite3-wbag", "sqlite3", [f"wbag_{k}.db3" for k in range(5)], 6074),  # 4, split files
        ("rosbag2_tests-mcap-wrong_rmw_test", "mcap", ["wrong_rmw_test_0.mcap"], 7),  # 6
        ("rosbag2_tests-sqlite3-cdr_test", "sqlite3", ["cdr_test_0.db3"], 7),  # 7
        ("rosbag2_tests-sqlite3-bag_with_topics_and_service_events", "sqlite3", None, 10),  # 8
    ],
)
def test_what_is_read_of_rosbag2_s_own(name, storage, files, count):
    meta = read_metadata(BAGS / name)
    assert meta.storage == storage and meta.message_count == count and meta.compression_mode == ""
    if files is not None:
        assert [f.name for f in meta.files] == files
    assert all(f.parent == BAGS / name and f.is_file() for f in meta.files)
    raw = yaml.safe_load((BAGS / name / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert set(meta.topics) == {
        (t["topic_metadata"]["name"], t["topic_metadata"]["type"]) for t in raw["topics_with_message_count"]
    }


def _bag(tmp_path: Path) -> Path:
    path = tmp_path / "bag"
    with Bag2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection(
            "/a", "std_msgs/msg/String", typestore=ROS2_STORE, offered_qos_profiles=[_qos(True)]
        )
        writer.write(
            connection,
            5,
            bytes(ROS2_STORE.serialize_cdr(ROS2_STORE.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String")),
        )
    return path


def _edit(bag: Path, **changes) -> None:
    path = bag / "metadata.yaml"
    document = yaml.safe_load(path.read_text())
    document["rosbag2_bagfile_information"].update(changes)
    path.write_text(yaml.safe_dump(document))


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"relative_file_paths": ["gone.db3"]}, "metadata.yaml lists storage files that are missing: gone.db3"),
        ({"relative_file_paths": []}, "metadata.yaml lists no storage files"),
        ({"compression_format": "lz4", "compression_mode": "file"}, "compression lz4 in file mode is not supported"),
    ],
)
def test_a_metadata_yaml_that_cannot_be_used_says_why_and_the_files_are_read_alone(tmp_path, changes, words):
    bag = _bag(tmp_path)
    _edit(bag, **changes)
    with pytest.raises(MetadataError, match=words):
        read_metadata(bag)
    with open_reader(str(bag)) as reader:  # read from its database instead, with a word
        messages = [r for r in reader.records() if hasattr(r, "messages")]
        assert words in reader.damage.notes[0] and "ros2 bag reindex" in reader.damage.notes[0]
        assert not reader.damage.lost and messages and messages[0].message_count == 1


def test_unreadable_yaml_and_a_storage_named_by_its_files(tmp_path):
    bag = _bag(tmp_path)
    _edit(bag, storage_identifier="")
    assert read_metadata(bag).storage == "sqlite3"  # as its files are named
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(MetadataError, match=r"not a readable rosbag2 metadata\.yaml"):
        read_metadata(bag)
    (bag / "metadata.yaml").unlink()
    with pytest.raises(MetadataError, match=r"no metadata\.yaml"):
        read_metadata(bag)


def test_custom_data_of_the_wrong_kind_is_not_carried(tmp_path):
    bag = _bag(tmp_path)
    _edit(bag, custom_data=["a", "b"])
    with open_reader(str(bag)) as reader:
        assert reader.info.custom_data == {}
        assert reader.damage.notes == [
            "metadata.yaml: custom_data is a list, not a mapping of strings; it is not carried into OUTPUT"
        ]


def test_qos_profiles_of_any_version_s_text_as_rosbags_reads_them(tmp_path):
    """The v9 list scanbatch writes from a storage's QoS text is what rosbags parses from that same text."""
    bag = _bag(tmp_path)
    with Bag2Reader(bag) as reader:
        (expected,) = reader.connections[0].ext.offered_qos_profiles
    v8_text = """- history: 3
  depth: 0
  reliability: 1
  durability: 1
  deadline:
    sec: 2147483647
    nsec: 4294967295
  lifespan:
    sec: 2147483647
    nsec: 4294967295
  liveliness: 1
  liveliness_lease_duration:
    sec: 2147483647
    nsec: 4294967295
  avoid_ros_namespace_conventions: false"""
    (profile,) = qos_list(v8_text)
    assert profile == {
        "history": expected.history.name.lower(),
        "depth": expected.depth,
        "reliability": expected.reliability.name.lower(),
        "durability": expected.durability.name.lower(),
        "deadline": {"sec": expected.deadline.sec, "nsec": expected.deadline.nsec},
        "lifespan": {"sec": expected.lifespan.sec, "nsec": expected.lifespan.nsec},
        "liveliness": expected.liveliness.name.lower(),
        "liveliness_lease_duration": {
            "sec": expected.liveliness_lease_duration.sec,
            "nsec": expected.liveliness_lease_duration.nsec,
        },
        "avoid_ros_namespace_conventions": False,
    }
    assert qos_list(yaml.safe_dump([profile])) == [profile]  # version 9's names read back the same
    assert qos_list("") == [] and qos_list("- history: 1") == [] and qos_list("{a: [") == []
    assert qos_list("- &a [" + "*a, " * 10) == []  # a hostile text is refused, not expanded


def test_the_output_s_compression_mode():
    bag = SourceInfo(family="rosbag2", path="in", compression="zstd", compression_mode="file")
    other = SourceInfo(family="mcap", path="in.mcap", compression="zstd")
    assert compression_mode(bag, "sqlite3", None) == "file" and compression_mode(other, "sqlite3", None) == ""
    assert compression_mode(bag, "sqlite3", "none") == ""
    assert (
        compression_mode(other, "sqlite3", "zstd") == "message" and compression_mode(other, "mcap", "zstd") == "storage"
    )


def test_split_databases_without_metadata_are_read_in_their_number_s_order(tmp_path):
    source = BAGS / "rosbag2_py-sqlite3-reindex_multiple_files"
    bag = tmp_path / "bag"
    shutil.copytree(source, bag)
    with open_reader(str(bag)) as reader:
        assert reader.damage.notes[0].startswith("no metadata.yaml; read ")
        assert reader.info.custom_data == {} and reader.info.storage == "sqlite3"
        times = [m.log_time for r in reader.records() if hasattr(r, "log_time") for m in [r]]
    assert times and times == sorted(times)
