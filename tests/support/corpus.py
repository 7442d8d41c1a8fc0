"""The corpus: recordings written by other tools, kept in tests/data or written here by those tools' own writers.

Sources: rosbag2's test resources, other ROS1 bag readers' fixtures and drivers' bags, real scanner bags
(tests/data, see its README); MCAP files laid out record by record with Foxglove's @mcap/core in every way
the format allows (tests/corpus/mcap_variants.mjs); files of the mcap Python writer with each option; bags
of rosbags' writers (ROS1: none/bz2/lz4; ROS 2: sqlite3/mcap, every compression mode, versions 8 and 9);
and a few files that are not recordings. ``fast`` entries run in ``make test``, all of them with
``pytest -m corpus``.
"""

from __future__ import annotations

import base64
import itertools
import json
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from recordings import ROS1_STORE, ROS2_STORE, SCAN, _qos, _scan_message, scans_from_batch, serialize
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys.msg import denormalize_msgtype

from scanbatch.simulate import simulate_scans

DATA = Path(__file__).parents[1] / "data"
VARIANTS_SCRIPT = Path(__file__).parent / "corpus" / "mcap_variants.mjs"


@dataclass(frozen=True)
class Entry:
    """One corpus recording: how to put it in a folder, and what scanbatch must make of it."""

    name: str
    source: str
    make: Callable[[Path], Path] = field(compare=False, repr=False)  # (folder) -> INPUT
    fast: bool = False
    lossy: bool = False  # the input itself lost data: exit 1, every output holds what could be read
    unreadable: bool = False  # not a recording: exit 3 for info and filter
    fleet: bool = False  # a folder of several recordings: refused (3) but by filter into a folder (a fleet)


# -- tests/data ------------------------------------------------------------------------------------------


def _copy(source: Path) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:  # a copy: sqlite may touch a -shm file beside a database it reads
        target = folder / source.name
        if source.is_dir():
            shutil.copytree(source, target)
        else:
            shutil.copy(source, target)
        return target

    return make


_FAST_DATA = {
    "rosbag2_py-mcap-talker",
    "rosbag2_py-mcap-convert_a",
    "rosbag2_py-mcap-reindex_multiple_files",
    "rosbag2_py-sqlite3-talker",
    "rosbag2_py-sqlite3-convert_a",
    "rosbag2_tests-mcap-bag_with_topics_and_service_events",
    "rosbag2_tests-sqlite3-bag_with_topics_and_service_events",
    "rosbag2_transport-mcap-test_bag_for_seek",
    "rosbag2_transport-sqlite3-test_bag_for_seek",
    "rosbag2_tests-mcap-wrong_rmw_test",
    "ros2bag-empty_bag",
    "only_services.mcap",
    "rosbag.js-example-lz4.bag",
    "rosbag.js-no-messages.bag",
    "scan_tools_laser_scan_matcher_demo.bag",
}


def data_entries() -> list[Entry]:
    entries = []
    for bag in sorted((DATA / "rosbag2").iterdir()):
        if bag.name == "rosbag2_cpp-bags":  # four recordings in one folder: each alone (the folder: below)
            for file in sorted(bag.iterdir()):
                entries.append(Entry(file.name, "rosbag2 resources", _copy(file), fast=file.name in _FAST_DATA))
            entries.append(Entry(bag.name, "rosbag2 resources", _copy(bag), fast=True, unreadable=True, fleet=True))
        else:
            entries.append(Entry(bag.name, "rosbag2 resources", _copy(bag), fast=bag.name in _FAST_DATA))
    for file in sorted((DATA / "ros1").iterdir()):
        entries.append(Entry(file.name, "ROS1 fixtures", _copy(file), fast=file.name in _FAST_DATA))
    for file in sorted((DATA / "real").iterdir()):
        entries.append(Entry(file.name, "real scanners", _copy(file), fast=file.name in _FAST_DATA))
    return entries


# -- content for the generated files ---------------------------------------------------------------------


def scan_payloads(encoding: str, n: int = 12) -> list[tuple[int, bytes]]:
    """(log time, payload) of ``n`` simulated LaserScans, serialised by rosbags."""
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    scans = scans_from_batch(simulate_scans(n, beams=60, seed=3))
    return [(10**9 + 10**8 * i, serialize(_scan_message(s, store), SCAN, encoding)) for i, s in enumerate(scans)]


def _string(text: str, encoding: str) -> bytes:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    return serialize(store.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String", encoding)


QOS_TEXT = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 0\n    nsec: 0\n"
    "  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n"
    "    nsec: 0\n  avoid_ros_namespace_conventions: false"
)


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def mcap_content(kind: str) -> tuple[str, list[dict]]:
    """(profile, records) for the @mcap/core variants: ``ros2`` (cdr scans and strings), ``ros1`` (ros1 scans),
    ``foreign`` (opaque encodings, a schemaless channel, log times out of order, as mcap's conformance inputs
    have them), ``empty`` (no record at all). Each but ``empty`` has an attachment and a metadata record."""
    if kind == "empty":
        return "", []
    if kind == "foreign":
        records = [
            {"type": "Schema", "id": 1, "name": "Example", "encoding": "c", "data": _b64(b"\x04\x05\x06")},
            {
                "type": "Channel",
                "id": 1,
                "schemaId": 1,
                "topic": "example",
                "messageEncoding": "a",
                "metadata": [["foo", "bar"]],
            },
            {"type": "Channel", "id": 2, "schemaId": 0, "topic": "plain", "messageEncoding": "text", "metadata": []},
        ]
        for sequence, t in enumerate([0, 2, 1, 3, 3, 5, 4, 7, 8, 9]):
            records.append(
                {
                    "type": "Message",
                    "channelId": 1 + sequence % 2,
                    "sequence": sequence,
                    "logTime": str(t),
                    "publishTime": str(t),
                    "data": _b64(bytes([1, 2, 3, sequence])),
                }
            )
        profile = ""
    else:
        encoding = "ros1" if kind == "ros1" else "cdr"
        schema_encoding = "ros1msg" if kind == "ros1" else "ros2msg"
        store = ROS1_STORE if kind == "ros1" else ROS2_STORE
        name = denormalize_msgtype(SCAN) if kind == "ros1" else SCAN
        text = store.generate_msgdef(SCAN, ros_version=1 if kind == "ros1" else 2)[0]
        string_name = "std_msgs/String" if kind == "ros1" else "std_msgs/msg/String"
        string_text = store.generate_msgdef("std_msgs/msg/String", ros_version=1 if kind == "ros1" else 2)[0]
        meta = [["callerid", "/laser"], ["latching", "0"]] if kind == "ros1" else [["offered_qos_profiles", QOS_TEXT]]
        records = [
            {"type": "Schema", "id": 3, "name": name, "encoding": schema_encoding, "data": _b64(text.encode())},
            {
                "type": "Schema",
                "id": 1,
                "name": string_name,
                "encoding": schema_encoding,
                "data": _b64(string_text.encode()),
            },
            {
                "type": "Channel",
                "id": 7,
                "schemaId": 3,
                "topic": "/scan",
                "messageEncoding": encoding,
                "metadata": meta,
            },
            {
                "type": "Channel",
                "id": 2,
                "schemaId": 1,
                "topic": "/chatter",
                "messageEncoding": encoding,
                "metadata": meta[:1],
            },
        ]
        for i, (t, data) in enumerate(scan_payloads(encoding)):
            records.append(
                {
                    "type": "Message",
                    "channelId": 7,
                    "sequence": i,
                    "logTime": str(t),
                    "publishTime": str(t + 5),
                    "data": _b64(data),
                }
            )
            if i % 3 == 0:
                records.append(
                    {
                        "type": "Message",
                        "channelId": 2,
                        "sequence": i,
                        "logTime": str(t + 1),
                        "publishTime": str(t + 1),
                        "data": _b64(_string(f"hi {i}", encoding)),
                    }
                )
        profile = kind
    records.insert(3, {"type": "Metadata", "name": "myMetadata", "metadata": [["foo", "bar"], ["site", "lab"]]})
    records.append(
        {
            "type": "Attachment",
            "name": "calibration.yaml",
            "mediaType": "text/yaml",
            "logTime": "2",
            "createTime": "1",
            "data": _b64(b"range_offset: 0.02\n"),
        }
    )
    return profile, records


# -- @mcap/core layouts ------------------------------------------------------------------------------------

_REPEATS = {
    "": {},
    "rs": {"repeatSchemas": True},
    "rc": {"repeatChannels": True},
    "rs-rc": {"repeatSchemas": True, "repeatChannels": True},
}


def _chunk_layouts() -> dict[str, dict]:
    layouts = {"flat": {"chunkMessages": 0}}
    for per, mx, cx, lz4, outside in itertools.product((4, 1000), (0, 1), (0, 1), (0, 1), (0, 1)):
        name = "-".join(
            part
            for part in (
                "ch" if per == 1000 else "ch4",
                "mx" if mx else "",
                "cx" if cx else "",
                "lz4" if lz4 else "",
                "defs-out" if outside else "",
            )
            if part
        )
        layouts[name] = {
            "chunkMessages": per,
            "messageIndex": bool(mx),
            "chunkIndex": bool(cx),
            "compression": "lz4" if lz4 else "",
            "definitionsOutside": bool(outside),
        }
    return layouts


_EXTRAS = [  # cycled through the layouts, so that each comes with and without every optional part
    {"statistics": True, "attachmentIndex": True, "metadataIndex": True, "summaryOffsets": True},
    {"statistics": True, "pad": True},
    {"summaryOffsets": True, "attachmentIndex": True, "noCrcs": True},
    {},
    {"statistics": True, "metadataIndex": True, "summaryOffsets": True, "pad": True, "noCrcs": True},
]

# Fast: the layouts that tell readers apart (the findings among them).
_FAST_VARIANTS = {
    "ros2-flat",  # no chunks, no summary, no index at all
    "ros2-ch-mx-cx-rs-rc",  # the usual full layout
    "ros2-ch-mx-cx-rc",  # channels repeated in the summary, schemas only inside the chunk (item 1)
    "ros2-flat-rc",  # the same without chunks
    "ros2-ch4-lz4-defs-out",  # several lz4 chunks without any index, definitions outside them
    "ros1-ch4-mx-cx-rs-rc",
    "ros1-ch-rc",
    "foreign-ch-mx-cx-rs-rc",
    "foreign-flat",
    "empty-flat",
}


def mcap_variants() -> list[tuple[str, str, dict]]:
    """(name, content kind, layout) of every @mcap/core file."""
    out = []
    for kind in ("ros2", "ros1", "foreign"):
        for number, (layout_name, layout) in enumerate(_chunk_layouts().items()):
            for repeat_number, (repeat, flags) in enumerate(_REPEATS.items()):
                name = "-".join(p for p in (kind, layout_name, repeat) if p)
                extras = _EXTRAS[(number + repeat_number) % len(_EXTRAS)]
                if name in _FAST_VARIANTS:
                    extras = _EXTRAS[0]
                out.append((name, kind, layout | flags | extras))
    out.append(("empty-flat", "empty", {"chunkMessages": 0}))
    out.append(("empty-flat-st", "empty", {"chunkMessages": 0, "statistics": True, "summaryOffsets": True}))
    return out


def write_mcap_files(script: Path, folder: Path, files: dict[str, tuple[str, dict]]) -> dict[str, Path]:
    """MCAP files laid out by tests/corpus/mcap_variants.mjs, all by one node process: name -> (content kind,
    layout) in, name -> file out."""
    folder.mkdir(parents=True, exist_ok=True)
    contents = {kind: mcap_content(kind) for kind in {kind for kind, _ in files.values()}}
    jobs, paths = [], {}
    for name, (kind, layout) in files.items():
        paths[name] = folder / f"{name}.mcap"
        profile, records = contents[kind]
        jobs.append({"path": str(paths[name]), "profile": profile, "records": records, "layout": layout})
    spec = folder / "jobs.json"
    spec.write_text(json.dumps(jobs))
    done = subprocess.run(["node", str(script), str(spec)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return paths


def write_mcap_variants(script: Path, folder: Path) -> dict[str, Path]:
    """Every @mcap/core variant of the corpus; name -> file."""
    return write_mcap_files(script, folder, {name: (kind, layout) for name, kind, layout in mcap_variants()})


def mcap_variant_entries(written: Callable[[], dict[str, Path]]) -> list[Entry]:
    def make(name: str) -> Callable[[Path], Path]:
        return lambda folder: _copy(written()[name])(folder)

    return [Entry(name, "@mcap/core", make(name), fast=name in _FAST_VARIANTS) for name, _, _ in mcap_variants()]


# -- the mcap Python writer ------------------------------------------------------------------------------


def _mcap_python(options: dict) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / "python.mcap"
        with path.open("wb") as stream:
            writer = McapWriter(stream, chunk_size=4000, **options)
            writer.start("ros2", "tests: mcap python writer")
            text = ROS2_STORE.generate_msgdef(SCAN, ros_version=2)[0]
            scan = writer.register_schema(SCAN, "ros2msg", text.encode())
            chatter = writer.register_schema(
                "std_msgs/msg/String",
                "ros2msg",
                ROS2_STORE.generate_msgdef("std_msgs/msg/String", ros_version=2)[0].encode(),
            )
            scans = writer.register_channel("/scan", "cdr", scan, {"offered_qos_profiles": QOS_TEXT})
            strings = writer.register_channel("/chatter", "cdr", chatter, {"offered_qos_profiles": QOS_TEXT})
            writer.add_metadata("robot", {"name": "testbot"})
            for i, (t, data) in enumerate(scan_payloads("cdr")):
                writer.add_message(scans, t, data, t + 3, sequence=i)
                writer.add_message(strings, t + 1, _string(f"hello {i}", "cdr"), t + 1, sequence=i)
            writer.add_attachment(create_time=1, log_time=2, name="notes.txt", media_type="text/plain", data=b"ok")
            writer.finish()
        return path

    return make


def mcap_python_entries() -> list[Entry]:
    entries = []
    compressions = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
    for repeat_schemas, repeat_channels, chunking, compression in itertools.product(
        (True, False), (True, False), (True, False), compressions
    ):
        if not chunking and compression != "none":
            continue
        options = {
            "repeat_schemas": repeat_schemas,
            "repeat_channels": repeat_channels,
            "use_chunking": chunking,
            "compression": compressions[compression],
        }
        name = "-".join(
            [
                "chunked-" + compression if chunking else "unchunked",
                "schemas" if repeat_schemas else "no-schemas",
                "channels" if repeat_channels else "no-channels",
            ]
        )
        fast = name in (
            "chunked-zstd-no-schemas-channels",
            "unchunked-no-schemas-channels",
            "chunked-lz4-schemas-channels",
        )
        entries.append(Entry(f"mcap-python-{name}", "mcap writer", _mcap_python(options), fast=fast))
    bare = {
        "use_statistics": False,
        "use_summary_offsets": False,
        "index_types": IndexType.NONE,
        "repeat_schemas": False,
        "repeat_channels": False,
        "enable_crcs": False,
    }
    entries.append(Entry("mcap-python-bare", "mcap writer", _mcap_python(bare), fast=True))
    return entries


# -- rosbags' writers ------------------------------------------------------------------------------------


def _others(encoding: str) -> list[tuple[str, str, int, object]]:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    return [
        ("/chatter", "std_msgs/msg/String", 10**9 + 5 + 10**8 * i, store.types["std_msgs/msg/String"](data=f"s{i}"))
        for i in range(4)
    ]


def _bag1(compression: str, shuffled: bool = False, empty: bool = False) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / "rosbags.bag"
        writer = Bag1Writer(path)
        writer.chunk_threshold = 3000
        if compression != "none":
            writer.set_compression(Bag1Writer.CompressionFormat[compression.upper()])
        with writer:
            if empty:
                return path
            scan = writer.add_connection("/scan", SCAN, typestore=ROS1_STORE, callerid="/laser_node")
            chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ROS1_STORE, latching=1)
            messages = [(scan, t, data) for t, data in scan_payloads("ros1")]
            messages += [(chatter, t, serialize(m, "std_msgs/msg/String", "ros1")) for _, _, t, m in _others("ros1")]
            messages.sort(key=lambda m: m[1], reverse=shuffled)  # shuffled: chunks in reverse time order
            for connection, t, data in messages:
                writer.write(connection, t, data)
        return path

    return make


def _bag2(storage: str, mode: str, version: int) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / "rosbags_bag"
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        writer = Bag2Writer(path, version=version, storage_plugin=plugin)
        if mode != "none":
            writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
        writer.set_custom_data("site", "lab")
        with writer:
            qos = [_qos(False)]
            scan = writer.add_connection("/scan", SCAN, typestore=ROS2_STORE, offered_qos_profiles=qos)
            chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ROS2_STORE)
            for t, data in scan_payloads("cdr"):
                writer.write(scan, t, data)
            for _, _, t, message in _others("cdr"):
                writer.write(chatter, t, serialize(message, "std_msgs/msg/String", "cdr"))
        return path

    return make


def rosbags_entries() -> list[Entry]:
    entries = [Entry(f"rosbags-ros1-{c}", "rosbags writer", _bag1(c), fast=c == "lz4") for c in ("none", "bz2", "lz4")]
    entries.append(Entry("rosbags-ros1-unsorted-chunks", "rosbags writer", _bag1("bz2", shuffled=True), fast=True))
    entries.append(Entry("rosbags-ros1-empty", "rosbags writer", _bag1("none", empty=True)))
    fast = {"rosbags-sqlite3-message-v8", "rosbags-mcap-file-v9", "rosbags-mcap-storage-v9", "rosbags-sqlite3-none-v9"}
    for storage, mode, version in itertools.product(
        ("sqlite3", "mcap"), ("none", "file", "message", "storage"), (8, 9)
    ):
        if storage == "sqlite3" and mode == "storage":
            continue  # rosbags' sqlite3 writer has no storage compression
        name = f"rosbags-{storage}-{mode}-v{version}"
        entries.append(Entry(name, "rosbags writer", _bag2(storage, mode, version), fast=name in fast))
    return entries


# -- not recordings --------------------------------------------------------------------------------------


def _file(name: str, content: bytes) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        (folder / name).write_bytes(content)
        return folder / name

    return make


def other_entries() -> list[Entry]:
    return [
        Entry("empty-file.bag", "not recordings", _file("empty-file.bag", b""), fast=True, unreadable=True),
        Entry("ascii-file.txt", "not recordings", _file("ascii.txt", b"this is not a bag\n"), unreadable=True),
        Entry("rosbag-v1.2.bag", "not recordings", _file("old.bag", b"#ROSRECORD V1.2\n" + bytes(64)), unreadable=True),
    ]
