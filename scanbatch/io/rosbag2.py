"""ROS 2 bag directories (sqlite3 or mcap storage), read and written with rosbags.rosbag2."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Any

import apsw
import numpy as np
import yaml
from rosbags.interfaces import Connection as Bag2Connection
from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import ReaderError, StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v8, parse_qos

from scanbatch import bounded_yaml
from scanbatch.errors import DamagedInputError, UnreadableInputError
from scanbatch.io.definitions import Ros2Definition, check_ros2_topic, ros2_definition
from scanbatch.io.folders import STORAGE_SUFFIXES, storage_files
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, inflate, inflate_file
from scanbatch.io.recording import (
    ROSBAG2,
    Connection,
    DamageLog,
    Extra,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    check_promised,
)
from scanbatch.io.sqlite_copy import FileAdoption, Spans, copy_table, has_log, read_only, same_schema, writing

_SCHEMA_ENCODING = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
_DEFINITION_FORMAT = {encoding: format for format, encoding in _SCHEMA_ENCODING.items()}
_READ_ERRORS = (ReaderError, AssertionError, KeyError, ValueError, TypeError, OSError, yaml.YAMLError, apsw.Error)
MAX_METADATA_BYTES = 4 << 20  # rosbag2 writes a few kilobytes; PyYAML reads about 70 KB a second


def bag_metadata(directory: Path) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml (read within the bounds of
    scanbatch.bounded_yaml: a hostile one is refused, not expanded)."""
    path = directory / "metadata.yaml"
    if not path.is_file():
        raise DamagedInputError(f"{directory}: no metadata.yaml")
    try:
        info = bounded_yaml.load(bounded_yaml.read_text(path, MAX_METADATA_BYTES))["rosbag2_bagfile_information"]
    except (OSError, ValueError, yaml.YAMLError, TypeError, KeyError) as err:
        reason = f"not UTF-8 text ({err.reason})" if isinstance(err, UnicodeDecodeError) else str(err)
        raise DamagedInputError(f"{path}: not a readable rosbag2 metadata.yaml ({reason})") from None
    if not isinstance(info, dict):
        raise DamagedInputError(f"{path}: rosbag2_bagfile_information is not a mapping")
    return info


def open_rosbag2(path: Path, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> Reader:
    """A ROS 2 bag directory (or a lone .db3): uncompressed mcap storage is read with scanbatch's own MCAP reader,
    the rest (sqlite3, compressed bags) with rosbags'; ``max_chunk``: --max-chunk-size."""
    found = _mcap_storage(path) if path.is_dir() else None
    if found is None:
        return Rosbag2Reader(path, strict, max_chunk)
    from scanbatch.io.rosbag2_mcap import McapBagReader

    meta, files, problem = found
    damage = DamageLog(str(path), strict)
    if problem:
        damage.note(
            problem,
            f"read {', '.join(f.name for f in files)} on their own (`ros2 bag reindex {path}` rebuilds metadata.yaml)",
            lost=False,
        )
    info = SourceInfo(
        family=ROSBAG2,
        path=str(path),
        storage="mcap",
        custom_data=custom_data(meta or {}, damage),
        message_count=_count(meta),
    )
    info.first_ns, info.last_ns = time_span(meta)
    return McapBagReader(files, damage, info, _count(meta), max_chunk)


def custom_data(meta: dict, damage: DamageLog) -> dict[str, str]:
    """metadata.yaml's ``custom_data``: a mapping of strings; anything else is not carried, with a word."""
    custom = meta.get("custom_data")
    if custom is None or isinstance(custom, dict):
        return {str(k): str(v) for k, v in (custom or {}).items()}
    damage.note(
        f"metadata.yaml: custom_data is a {type(custom).__name__}, not a mapping of strings",
        "it is not carried into OUTPUT",
        lost=False,
    )
    return {}


def _mcap_storage(directory: Path) -> tuple[dict | None, list[Path], str] | None:
    """For a bag in uncompressed mcap storage: its metadata (None when unreadable), the storage files to read, and
    what is wrong with its metadata ('' when nothing); None for any other bag."""
    try:
        meta, problem = bag_metadata(directory), ""
    except DamagedInputError as err:
        meta, problem = None, str(err).removeprefix(f"{directory}: ")
    files = _listed_files(directory, meta) if meta else None
    if files is None:
        files = storage_files(directory)
        problem = problem or "metadata.yaml lists storage files that are not there"
    if (meta or {}).get("compression_mode") or ((meta or {}).get("storage_identifier") or "mcap") != "mcap":
        return None
    if not files or any(f.suffix != ".mcap" for f in files):
        return None
    return meta, files, problem


def _listed_files(directory: Path, meta: dict) -> list[Path] | None:
    """The storage files metadata.yaml lists, in its order; None when one of them is not there."""
    names = meta.get("relative_file_paths")
    if not isinstance(names, list) or not names:
        return None
    files = [directory / str(name) for name in names]
    return files if all(f.is_file() for f in files) else None


def time_span(meta: dict | None) -> tuple[int | None, int | None]:
    """The log times of the first and last message as metadata.yaml states them (None, None: it does not)."""
    try:
        assert meta and int(meta["message_count"]) > 0
        start = int(meta["starting_time"]["nanoseconds_since_epoch"])
        return start, start + int(meta["duration"]["nanoseconds"])
    except (AssertionError, KeyError, TypeError, ValueError):
        return None, None


def _count(meta: dict | None) -> int | None:
    count = (meta or {}).get("message_count")
    return count if isinstance(count, int) and not isinstance(count, bool) else None


class Rosbag2Reader:
    """Reads a ROS 2 bag directory: every connection first, then the messages.

    When metadata.yaml is missing or does not match the files beside it, the storage files are read
    on their own (rosbags reads a .db3 or .mcap without its metadata), with a damage note.
    """

    def __init__(self, path: Path, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> None:
        """``path``: a bag directory, or a lone .db3/.mcap storage file (read on its own, without metadata);
        ``max_chunk``: the most a compressed message may decompress to."""
        self.damage = DamageLog(str(path), strict)
        self.max_chunk = max_chunk
        meta: dict = {}
        self._bags: list[Bag2Reader] = []
        self._unpacked: tempfile.TemporaryDirectory | None = None  # per-file compression: the files decompressed
        try:
            if path.is_file():
                self._bags = [self._open(path)]
            else:
                try:
                    meta = bag_metadata(path)
                except DamagedInputError as err:
                    meta, source = {}, None
                    self._bags = self._without_metadata(path, err)
                else:  # per-file compression: a file that does not decompress is damage, not a metadata problem
                    compressed_files = str(meta.get("compression_mode") or "").lower() == "file"
                    source = self._unpack(path, meta) if compressed_files else path
                if source is not None:
                    try:
                        self._bags = [self._open(source)]
                        _check_listed(self._bags[0], path)
                    except DamagedInputError as err:
                        self.close()
                        self._bags = self._without_metadata(path, err)
        except BaseException:
            self.close()
            raise
        bags = self._bags
        self._promised = _count(meta) if meta and not self.damage.notes else None  # metadata.yaml's, when it was read
        self._delivered = 0
        storage = meta.get("storage_identifier") or STORAGE_SUFFIXES[_first_file(path, bags).suffix]
        self.info = SourceInfo(
            family=ROSBAG2,
            path=str(path),
            storage=str(storage),
            compression=bags[0].compression_format or ("zstd" if self._unpacked else ""),
            compression_mode=bags[0].compression_mode or ("file" if self._unpacked else ""),
            custom_data=custom_data(meta, self.damage),
            message_count=sum(b.message_count for b in bags),
            connections_first=True,
        )
        self.info.first_ns, self.info.last_ns = time_span(meta)
        if self.info.first_ns is None and any(b.message_count for b in bags):
            self.info.first_ns = min(b.start_time for b in bags if b.message_count)
            self.info.last_ns = max(b.end_time for b in bags if b.message_count) - 1  # rosbags' end is exclusive

    def _unpack(self, directory: Path, meta: dict) -> Path:
        """Per-file compression: each storage file decompressed into a temporary bag folder (at most what its
        size can plausibly hold: rosbags' own reader has no bound), with a metadata.yaml that says so."""
        self._unpacked = tempfile.TemporaryDirectory(prefix="scanbatch-")
        folder = Path(self._unpacked.name)
        names = []
        try:
            for name in meta.get("relative_file_paths") or []:
                source = directory / PurePath(str(name)).name
                target = folder / source.stem  # bag_0.db3.zstd -> bag_0.db3, as rosbags names it
                with source.open("rb") as packed, target.open("wb") as plain:
                    inflate_file(packed, plain, os.fstat(packed.fileno()).st_size, f"{source}: a zstd file")
                names.append(target.name)
        except OSError as err:
            raise DamagedInputError(f"{directory}: cannot decompress its storage files ({err})") from None
        plain_meta = dict(meta, compression_mode="", compression_format="", relative_file_paths=names)
        (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": plain_meta}))
        return folder

    def _without_metadata(self, directory: Path, err: DamagedInputError) -> list[Bag2Reader]:
        """The storage files of a directory whose metadata.yaml is missing or wrong, each read on its own."""
        files = storage_files(directory)
        if not files:
            raise UnreadableInputError(f"{err}; and no .db3 or .mcap storage file is there to read") from None
        self.damage.note(
            str(err).removeprefix(f"{directory}: "),
            f"read {', '.join(f.name for f in files)} on their own (`ros2 bag reindex {directory}` rebuilds "
            "metadata.yaml)",
            lost=False,
        )
        bags = []
        for file in files:
            bags.append(self._open(file))
            self._bags = bags  # closed by __init__ if a later file fails
        return bags

    @staticmethod
    def _open(path: Path) -> Bag2Reader:
        try:
            bag = Bag2Reader(path)
            bag.open()
        except _READ_ERRORS as err:
            raise DamagedInputError(f"{path}: {_explain(err)}") from None
        return bag

    def records(self) -> Iterator[Record]:
        yield from self._records()
        check_promised(self.damage, self._promised, self._delivered, "metadata.yaml's message counts")

    def _records(self) -> Iterator[Record]:
        merged: dict[tuple[str, str], Connection] = {}  # storage files read on their own number topics anew
        per_bag = []
        for bag in self._bags:
            mapping = {}
            stored = _stored_topics(bag)
            for conn in bag.connections:
                key = (conn.topic, conn.msgtype)
                if key not in merged:
                    merged[key] = _connection(conn, len(merged) + 1, stored.get(key))
                    yield merged[key]
                mapping[conn.id] = merged[key]
            per_bag.append(mapping)
        if (table := SqliteTable.of(self._bags, per_bag, self.info)) is not None:
            self._delivered += table.message_count
            yield table
            return
        for bag, mapping in zip(self._bags, per_bag, strict=True):
            place = Path(str(bag.path))
            for db in [place] if place.is_file() else sorted(place.glob("*.db3")):
                if has_log(db):  # rosbags reads a database as immutable: its log's rows are skipped
                    self.damage.note(
                        f"{db}-wal: rows in this write-ahead log are not read (was the recorder killed?)",
                        "open the database once with sqlite3 to fold them in, then run again",
                        lost=True,
                    )
            compressed = self.info.compression_mode == "message"
            skipped: dict[str, list] = {}  # topic -> [count, first reason]: compressed messages that were refused
            try:
                for conn, timestamp, data in _stored_messages(bag) if compressed else bag.messages():
                    self._delivered += 1
                    if compressed:
                        try:
                            data = inflate(f"a zstd message on {conn.topic}", "zstd", data, self.max_chunk)
                        except DamagedInputError as err:
                            skipped.setdefault(conn.topic, [0, str(err)])[0] += 1
                            continue
                    yield RawMessage(mapping[conn.id], timestamp, timestamp, data)
            except _READ_ERRORS as err:
                self.damage.note(f"{bag.path}: {_explain(err)}", "the messages before the damage were read", True)
            for topic, (count, first) in skipped.items():
                self.damage.note(
                    f"{bag.path}: {count} messages on {topic} do not decompress within their allowance ({first})",
                    "they were left out",
                    lost=True,
                )

    def close(self) -> None:
        for bag in self._bags:
            with contextlib.suppress(Exception):
                bag.close()
        if self._unpacked is not None:
            self._unpacked.cleanup()


@dataclass
class SqliteTable:
    """Every message of a one-file, uncompressed sqlite3 bag, as one record.

    A sqlite3 writer copies it whole (a file copy, or inside sqlite: no row passes through Python); the
    pipeline reads only the scan topics out of it. Any other writer reads it message by message.
    """

    db: Path
    storage_ids: dict[int, int]  # our connection id -> topics.id in the database
    connections: dict[int, Connection]
    counts: dict[int, int]  # our connection id -> messages in the database (counted: metadata.yaml may be wrong)
    spans: Spans
    family: str = ROSBAG2
    bounded: bool = False

    def validate(self) -> None:
        """sqlite checks its pages as it reads them, and the writer checks a file copy (see FileAdoption)."""

    def release(self) -> None:
        """Nothing is held: rows are read as they are needed."""

    @staticmethod
    def of(bags: list[Bag2Reader], mappings: list[dict], info: SourceInfo) -> SqliteTable | None:
        if len(bags) != 1 or info.storage != "sqlite3" or info.compression_mode:
            return None
        bag = bags[0]
        storage = getattr(bag.storage, "storages", [bag.storage])
        if len(storage) != 1 or not hasattr(storage[0], "connections"):
            return None
        ids = {(c.topic, c.msgtype): c.id for c in storage[0].connections}
        mapping = mappings[0]
        try:
            storage_ids = {mapping[c.id].id: ids[(c.topic, c.msgtype)] for c in bag.connections}
        except KeyError:
            return None
        db = Path(str(storage[0].path))
        try:
            with contextlib.closing(read_only(db)) as conn:
                spans = conn.execute(
                    "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id"
                ).fetchall()
        except sqlite3.Error:
            return None  # read message by message, which reports the damage
        per_topic = {topic_id: count for topic_id, count, _, _ in spans}
        counts = {i: per_topic.get(storage_id, 0) for i, storage_id in storage_ids.items()}
        return SqliteTable(db, storage_ids, {c.id: c for c in mapping.values()}, counts, spans)

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(i for i, count in self.counts.items() if count)

    @property
    def span(self) -> tuple[int, int] | None:
        rows = [(first, last) for _, count, first, last in self.spans if count]
        return (min(f for f, _ in rows), max(last for _, last in rows)) if rows else None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def messages(self) -> Iterator[RawMessage]:
        return self.messages_of(self.storage_ids)

    def messages_of(self, connection_ids) -> Iterator[RawMessage]:
        """The messages of these connections in timestamp order, as rosbags' reader gives them (read here
        with one plain query: rosbags' reader costs more per row than sqlite does)."""
        ours = {self.storage_ids[i]: self.connections[i] for i in connection_ids if i in self.storage_ids}
        if not ours:
            return
        try:
            with contextlib.closing(read_only(self.db)) as conn:
                rows = conn.execute(
                    "SELECT topic_id, timestamp, data FROM messages "
                    f"WHERE topic_id IN ({', '.join(str(int(i)) for i in ours)}) ORDER BY timestamp, id"
                )
                for topic_id, timestamp, data in rows:
                    yield RawMessage(ours[topic_id], timestamp, timestamp, data)
        except sqlite3.Error as err:
            raise DamagedInputError(f"{self.db}: {_explain(err)}") from None


def _stored_messages(bag: Bag2Reader) -> Iterator[tuple[Any, int, bytes]]:
    """(connection, timestamp, data) of every message as stored: what rosbags' reader gives, without its
    per-message decompression, which has no bound (scanbatch.io.inflate decompresses them instead)."""
    ours = {(c.topic, c.msgtype): c for c in bag.connections}
    for storage in getattr(bag.storage, "storages", [bag.storage]):
        by_id = {c.id: ours[(c.topic, c.msgtype)] for c in storage.connections if (c.topic, c.msgtype) in ours}
        wanted = [c for c in storage.connections if c.id in by_id]
        if wanted:
            for stored, timestamp, data in storage.messages(wanted, None, None):
                yield by_id[stored.id], timestamp, data


def _check_listed(bag: Bag2Reader, directory: Path) -> None:
    """Raise DamagedInputError when a storage file holds messages of a topic metadata.yaml does not list
    (rosbags reads only the listed ones: the others would be lost)."""
    listed = {(c.topic, c.msgtype) for c in bag.connections}
    for storage in getattr(bag.storage, "storages", [bag.storage]):
        unlisted = sorted(
            c.topic for c in getattr(storage, "connections", ()) if c.msgcount and (c.topic, c.msgtype) not in listed
        )
        if unlisted:
            raise DamagedInputError(
                f"{directory}: metadata.yaml does not list {', '.join(unlisted)}, which have messages"
            )


def _first_file(path: Path, bags: list[Bag2Reader]) -> Path:
    files = [path] if path.is_file() else storage_files(path)
    return files[0] if files else Path(str(bags[0].path))


def _explain(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    if "locked" in text:
        return f"{text} (another process holds the database: is a recorder still running?)"
    if isinstance(err, apsw.Error) or "malformed" in text or "not a database" in text:
        return f"the SQLite database is damaged ({text}); `sqlite3 FILE .recover` may rescue what is left"
    return text


def _stored_topics(bag: Bag2Reader) -> dict[tuple[str, str], tuple[str, str]]:
    """(topic, type) -> (QoS text, type hash) as the bag's sqlite3 topics tables hold them, byte for byte."""
    out: dict[tuple[str, str], tuple[str, str]] = {}
    for storage in getattr(bag.storage, "storages", [bag.storage]):
        db = Path(str(getattr(storage, "path", "")))
        if db.suffix != ".db3" or not db.is_file():
            continue
        try:
            with contextlib.closing(read_only(db)) as conn:
                columns = {row[1] for row in conn.execute("PRAGMA table_info(topics)")}
                digest = "type_description_hash" if "type_description_hash" in columns else "''"
                for name, msgtype, qos, type_hash in conn.execute(
                    f"SELECT name, type, offered_qos_profiles, {digest} FROM topics"
                ):
                    out.setdefault((name, msgtype), (qos or "", type_hash or ""))
        except sqlite3.Error:
            continue  # rosbags' reading reports a damaged database
    return out


def _connection(conn, connection_id: int, stored: tuple[str, str] | None = None) -> Connection:
    """``stored``: the topic's QoS text and type hash as its database holds them (else rosbags' parse of them)."""
    qos, type_hash = stored or (dump_qos_v8(conn.ext.offered_qos_profiles), "")
    digest = conn.digest or type_hash
    metadata = {"offered_qos_profiles": qos} | ({"topic_type_hash": digest} if digest else {})
    return Connection(
        id=connection_id,
        topic=conn.topic,
        msgtype=conn.msgtype,
        encoding=conn.ext.serialization_format,
        msgdef=conn.msgdef.data,
        schema_encoding=_SCHEMA_ENCODING.get(conn.msgdef.format, ""),
        digest=digest,
        metadata=metadata,
        native=conn,
    )


@dataclass
class _NewTopic:
    """A topic the input does not have (filtered scans, clouds): created in the bag when first written (or
    at close), after every copied topic, so that those keep the input's topic ids."""

    topic: str
    msgtype: str
    definition: Ros2Definition
    qos: str  # offered_qos_profiles as the input's storage holds it
    connection: Any = None


class Rosbag2Writer:
    """Writes a ROS 2 bag directory with the input's compression, in ``storage`` (sqlite3 or mcap).

    Messages are stored in blocks (one executemany for an uncompressed sqlite3 bag). This writer works in
    the caller's thread: on a worker thread, sqlite's many short releases of the GIL made both threads
    slower than one. The file copy of an adopted input database is the exception (see ``FileAdoption``).
    """

    kept_metadata = frozenset({"offered_qos_profiles", "topic_type_hash"})  # what its topics table holds
    BLOCK = 512
    BLOCK_BYTES = 16 << 20  # a block is stored once it holds this many bytes, however few messages (large ones)
    HOLD = 64 << 20  # bytes of rows held back while an adopted input database is still being copied

    def __init__(self, directory: Path, source: SourceInfo, storage: str, compression: str | None = None) -> None:
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        self._bag = Bag2Writer(directory, version=Bag2Writer.VERSION_LATEST, storage_plugin=plugin)
        mode = compression_mode(source, storage, compression)
        if mode:
            self._bag.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
        for key, value in source.custom_data.items():
            self._bag.set_custom_data(str(key), str(value))
        self._bag.open()
        self._pending: list[tuple[Any, int, Any]] = []
        self._held = 0  # bytes in _pending
        self._store = _insert_rows if storage == "sqlite3" and not mode else _write_rows
        self._table_copies = storage == "sqlite3" and not mode
        self._mirrors: dict[int, Any] = {}  # input connection id -> output connection of the same topic
        self._new_topics: list[_NewTopic] = []
        self._adoption: FileAdoption | None = None
        self._messages = 0  # written so far
        self.lost: list[tuple[str, int]] = []  # an adopted database found damaged: what could not be copied

    def add_connection(self, like: Connection, topic: str):
        check_ros2_topic(like)
        new = _NewTopic(topic, like.msgtype, ros2_definition(like), like.metadata.get("offered_qos_profiles", ""))
        if topic != like.topic or like.id < 0:  # not a copy of an input topic (clouds have no input id)
            self._new_topics.append(new)
            return new
        if like.native is None:  # converted from ROS1: several publishers of one topic are one ROS 2 topic
            for connection in self._mirrors.values():
                if connection.topic == topic and connection.msgtype == like.msgtype:
                    self._mirrors[like.id] = connection
                    return connection
        self._send()
        connection = self._create(new)
        self._mirrors[like.id] = connection
        return connection

    def _create(self, topic: _NewTopic):
        """A topic as rosbags' Writer.add_connection stores it, but with the input's definition text, type hash and
        QoS text as they are: rosbags would parse the definition (refusing what its parser does not take) and
        re-serialise the QoS profiles."""
        bag, definition = self._bag, topic.definition
        try:
            qos = parse_qos(topic.qos)
        except Exception:  # a malformed QoS text: stored as it is, metadata.yaml lists no profiles
            qos = []
        connection = Bag2Connection(
            id=len(bag.connections) + 1,
            topic=topic.topic,
            msgtype=topic.msgtype,
            msgdef=MessageDefinition(
                _DEFINITION_FORMAT.get(definition.encoding, MessageDefinitionFormat.NONE), definition.text
            ),
            digest=definition.type_hash,
            msgcount=0,
            ext=ConnectionExtRosbag2(serialization_format="cdr", offered_qos_profiles=qos),
            owner=bag,
        )
        cursor = bag.storage.cursor
        if topic.msgtype not in bag.added_types and definition.encoding:  # none for a type without definition:
            cursor.execute(
                "INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                "type_description_hash) VALUES(?, ?, ?, ?)",
                (topic.msgtype, definition.encoding, definition.text, definition.type_hash),
            )
            bag.added_types.add(topic.msgtype)  # rosbags cannot read a row of encoding '' (rosbag2's way)
        cursor.execute(
            "INSERT INTO topics VALUES(?, ?, ?, ?, ?, ?)",
            (connection.id, topic.topic, topic.msgtype, "cdr", topic.qos, definition.type_hash),
        )
        bag.connections.append(connection)
        bag.counts[connection.id] = 0
        return connection

    def _connection(self, handle):
        if isinstance(handle, _NewTopic):
            if handle.connection is None:
                handle.connection = self._create(handle)
            return handle.connection
        return handle

    def write(self, handle, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._messages += 1
        self._held += len(data)
        self._pending.append((self._connection(handle), log_time, data))
        if len(self._pending) >= self.BLOCK or self._held >= self.BLOCK_BYTES:
            self._send(force=False)

    def write_block(self, handle, like: list[RawMessage], payloads: np.ndarray) -> None:
        """Write one payload row (of a (messages, bytes) uint8 array) per message of ``like``, at their log times."""
        connection = self._connection(handle)
        self._messages += len(like)
        self._held += payloads.nbytes
        self._pending.extend((connection, m.log_time, p) for m, p in zip(like, payloads, strict=True))
        self._send(force=False)

    def _send(self, force: bool = True) -> None:
        """Store the pending rows; while the input database is still being copied, only once ``HOLD`` bytes
        wait (or with ``force``)."""
        if self._adoption is not None:
            if not force and self._held < self.HOLD:
                return
            adoption, self._adoption = self._adoption, None
            self.lost += adoption.finish()
        if self._pending:
            block, self._pending, self._held = self._pending, [], 0
            with writing():
                self._store(self._bag, block)

    def copy_extra(self, extra: Extra) -> str | None:
        """A sqlite3 bag keeps no attachments or metadata records; rosbag2's own description of an mcap-storage bag
        (its ``rosbag2`` metadata record) is what this bag's metadata table holds anew."""
        if extra.kind == "metadata" and getattr(extra.native, "name", "") == "rosbag2":
            return None
        return f"a ROS 2 bag in sqlite3 storage has no {extra.kind} records"

    def copy_chunk(self, chunk) -> bool:
        """Copy a whole uncompressed sqlite3 bag's messages: as a file copy when nothing was written yet and
        the topic ids agree, else inside sqlite; False when neither can be done: then the caller copies
        message by message, which also reads around damage."""
        if not (self._table_copies and isinstance(chunk, SqliteTable) and chunk.channel_ids <= self._mirrors.keys()):
            return False
        targets = {chunk.storage_ids[i]: self._mirrors[i] for i in chunk.channel_ids}
        self._send()
        ids_agree = all(a == b.id for a, b in targets.items())
        every_row_mirrored = {topic_id for topic_id, *_ in chunk.spans} <= targets.keys()  # no rows of unlisted topics
        adopt = ids_agree and every_row_mirrored and not has_log(chunk.db) and same_schema(chunk.db)
        if self._messages == 0 and adopt:
            with writing():
                self._adoption = FileAdoption(self._bag, chunk.db, chunk.spans, targets)
            return True
        try:
            copy_table(self._bag, chunk.db, chunk.spans, targets)
        except (sqlite3.Error, OSError, AttributeError):
            return False
        return True

    def close(self) -> None:
        for topic in self._new_topics:
            self._connection(topic)  # a topic nothing was written on is in the bag all the same
        self._send()
        with writing():
            self._bag.close()

    def abort(self) -> None:
        if self._adoption is not None:
            self._adoption.cancel()
        with contextlib.suppress(Exception):
            self._bag.abort()


def compression_mode(source: SourceInfo, storage: str, compression: str | None) -> str:
    """rosbag2's compression mode for the output ('' for none): --compression zstd compresses MCAP storage
    by its chunks (what rosbag2's mcap plugin does itself, and what Foxglove and the mcap CLI read; ros2/rosbag2
    #1533) and sqlite3 storage message by message (the database stays readable row by row); without
    --compression, like the input."""
    if compression is None:
        return source.compression_mode if source.family == ROSBAG2 else ""
    if compression == "none":
        return ""
    return "storage" if storage == "mcap" else "message"


def _write_rows(bag: Bag2Writer, rows: list[tuple[Any, int, Any]]) -> None:
    for connection, timestamp, data in rows:
        bag.write(connection, timestamp, bytes(data))


def _insert_rows(bag: Bag2Writer, rows: list[tuple[Any, int, Any]]) -> None:
    """What Writer.write does for an uncompressed sqlite3 bag, as one executemany (rosbags
    spends more per row in Python than sqlite does storing it)."""
    bag.storage.cursor.executemany(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)", [(c.id, t, d) for c, t, d in rows]
    )
    for connection, _, _ in rows:
        bag.counts[connection.id] += 1
    times = [t for _, t, _ in rows]
    bag.min_timestamp = min(bag.min_timestamp, *times)
    bag.max_timestamp = max(bag.max_timestamp, *times)
