"""What a recording holds, read by code that is not scanbatch's: the mcap library (record by record, every CRC
checked), sqlite3 itself, rosbags, and ROS1's own rosbag where rosbags refuses a bag.

A ``View`` is what the corpus test compares an output with its input by: every message (topic, log and
publish time, a digest of its bytes), every connection (type, encoding, definition, metadata), attachments
and metadata records.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import subprocess
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's python3-rosbag: ROS1's own reader


@dataclass(frozen=True)
class ConnectionView:
    type: str
    encoding: str  # message encoding
    definition: str
    definition_encoding: str | None  # None: the family has no such field (ROS1 bags)
    metadata: tuple[tuple[str, str], ...]

    def meta(self) -> dict[str, str]:
        return dict(self.metadata)


@dataclass
class View:
    family: str  # mcap, rosbag1, rosbag2
    messages: Counter = field(default_factory=Counter)  # (topic, log_time, publish_time | None, sha256) -> n
    connections: dict[str, set[ConnectionView]] = field(default_factory=dict)  # by topic
    attachments: list[tuple] = field(default_factory=list)  # (name, media type, log time, create time, sha256)
    metadata: list[tuple] = field(default_factory=list)  # (name, ((key, value), ...))
    verbatim: bool = True  # connection metadata and definitions as stored (False: as rosbags parsed them)

    def add_connection(self, topic: str, connection: ConnectionView) -> None:
        self.connections.setdefault(topic, set()).add(connection)

    def count(self, topic: str) -> int:
        return sum(n for (t, *_), n in self.messages.items() if t == topic)

    @property
    def total(self) -> int:
        return sum(self.messages.values())


def digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# -- MCAP -------------------------------------------------------------------------------------------------


def view_mcap(path: Path, into: View | None = None, payload=bytes) -> View:
    """Every record of an MCAP file in order (chunks opened, CRCs checked), resolved as the spec says: a channel's
    schema by id, wherever its record is; ``payload``: what a message's data is (decompressed, in a ROS 2 bag
    compressed message by message)."""
    view = into or View("mcap")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    with path.open("rb") as stream:
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                messages.append(record)
            elif isinstance(record, Attachment):
                view.attachments.append(
                    (record.name, record.media_type, record.log_time, record.create_time, digest(record.data))
                )
            elif isinstance(record, Metadata):
                view.metadata.append((record.name, tuple(record.metadata.items())))
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        view.add_connection(
            channel.topic,
            ConnectionView(
                schema.name if schema else "",
                channel.message_encoding,
                schema.data.decode() if schema else "",
                schema.encoding if schema else "",
                tuple(channel.metadata.items()),
            ),
        )
    for m in messages:
        view.messages[(channels[m.channel_id].topic, m.log_time, m.publish_time, digest(payload(m.data)))] += 1
    return view


def check_indexed(path: Path) -> int:
    """An output's summary is whole: the mcap library's indexed reader reads every message through it, and the
    statistics count them. Returns the count."""
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        count = sum(1 for _ in reader.iter_messages(log_time_order=False))
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == count
        assert set(summary.statistics.channel_message_counts) <= set(summary.channels)
        for channel in summary.channels.values():
            assert channel.schema_id == 0 or channel.schema_id in summary.schemas
        list(reader.iter_attachments())
        list(reader.iter_metadata())
    return count


# -- ROS1 bags --------------------------------------------------------------------------------------------

_ROSBAG_SCRIPT = """
import hashlib, json, sys, rosbag
text = lambda v: v.decode() if isinstance(v, bytes) else v
bag = rosbag.Bag(sys.argv[1])
connections = [
    {"topic": text(c.topic), "type": text(c.datatype), "definition": text(c.msg_def),
     "meta": {text(k): text(v) for k, v in c.header.items() if text(k) in ("callerid", "latching")}}
    for c in bag._connections.values()
]
messages = [[t, m.to_nsec(), hashlib.sha256(raw[1]).hexdigest()]
            for t, raw, m in bag.read_messages(raw=True)]
print(json.dumps({"connections": connections, "messages": messages}))
"""


def view_bag1(path: Path) -> View:
    """rosbags' reader; a bag rosbags refuses (the 2010 bag's index) is read by ROS1's own rosbag."""
    from rosbags.rosbag1 import Reader

    view = View("rosbag1")
    try:
        with Reader(path) as reader:
            for c in reader.connections:
                meta = {"callerid": c.ext.callerid, "latching": c.ext.latching}
                view.add_connection(
                    c.topic,
                    ConnectionView(
                        c.msgtype,
                        "ros1",
                        c.msgdef.data,
                        None,
                        tuple((k, str(v)) for k, v in meta.items() if v is not None),
                    ),
                )
            for c, t, data in reader.messages():
                view.messages[(c.topic, t, None, digest(bytes(data)))] += 1
        return view
    except Exception as err:  # rosbags refuses it: ROS1's own reader decides
        if not Path(SYSTEM_PYTHON).exists():
            raise
        done = subprocess.run([SYSTEM_PYTHON, "-c", _ROSBAG_SCRIPT, str(path)], capture_output=True, text=True)
        if done.returncode != 0:
            raise AssertionError(f"neither rosbags ({err}) nor ROS1's rosbag read {path}: {done.stderr}") from None
    from rosbags.typesys.msg import normalize_msgtype

    data = json.loads(done.stdout)
    for c in data["connections"]:
        view.add_connection(
            c["topic"],
            ConnectionView(normalize_msgtype(c["type"]), "ros1", c["definition"], None, tuple(c["meta"].items())),
        )
    for topic, t, sha in data["messages"]:
        view.messages[(topic, t, None, sha)] += 1
    return view


# -- ROS 2 bags -------------------------------------------------------------------------------------------


def view_bag2(path: Path) -> View:
    """A bag directory (or a lone .db3): sqlite3 databases through sqlite3, mcap storage through the mcap library;
    a bag compressed per file read from its files decompressed (with zstandard), one compressed per message with
    each payload decompressed."""
    import tempfile

    import zstandard

    view = View("rosbag2")
    if path.is_file():
        _view_db3(path, view)
        return view
    meta = {}
    if (path / "metadata.yaml").exists():
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    mode = (meta.get("compression_mode") or "").lower()
    payload = zstandard.ZstdDecompressor().decompress if mode == "message" else bytes
    names = meta.get("relative_file_paths") or sorted(p.name for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    with tempfile.TemporaryDirectory() as unpacked:
        for name in names:
            file = path / Path(name).name
            if mode == "file":
                plain = Path(unpacked, file.name.removesuffix(".zstd"))
                with file.open("rb") as packed, plain.open("wb") as out:
                    zstandard.ZstdDecompressor().copy_stream(packed, out)
                file = plain
            if file.suffix == ".mcap":
                view_mcap(file, view, payload)
            else:
                _view_db3(file, view, payload)
    return view


def _view_db3(db: Path, view: View, payload=bytes) -> None:
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        definitions = {}
        if "message_definitions" in tables:
            for msgtype, encoding, text in conn.execute(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
            ):
                definitions.setdefault(msgtype, (text, encoding))
        columns = {row[1] for row in conn.execute("PRAGMA table_info(topics)")}
        hashes = "type_description_hash" if "type_description_hash" in columns else "''"
        topics = {}
        for topic_id, name, msgtype, fmt, qos, type_hash in conn.execute(
            f"SELECT id, name, type, serialization_format, offered_qos_profiles, {hashes} FROM topics"
        ):
            topics[topic_id] = name
            text, encoding = definitions.get(msgtype, ("", ""))
            meta = (("offered_qos_profiles", qos),) + ((("topic_type_hash", type_hash),) if type_hash else ())
            view.add_connection(name, ConnectionView(msgtype, fmt, text, encoding, meta))
        for topic_id, t, data in conn.execute("SELECT topic_id, timestamp, data FROM messages"):
            view.messages[(topics[topic_id], t, None, digest(payload(bytes(data))))] += 1
    finally:
        conn.close()


def view_any(path: Path) -> View:
    if path.is_dir() or path.suffix == ".db3":
        return view_bag2(path)
    if path.read_bytes()[:5] == b"\x89MCAP":
        return view_mcap(path)
    return view_bag1(path)
