"""Writing ROS 2 bags in sqlite3 storage: scanbatch's own storage writer, on Python's sqlite3.

The bag is ``<bag>/<bag>_0.db3`` in rosbag2's schema version 4 (the tables rosbag2 and rosbags write) and the
metadata.yaml beside it (scanbatch.io.rosbag2.metadata). Topics keep the input's definition text, type hash
and QoS text as they are; new topics (filtered scans, clouds) are created after the copied ones, so that a
one-file input bag can become the output database by a file copy (see sqlite_copy).
"""

from __future__ import annotations

import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zstandard

from scanbatch.io.definitions import Ros2Definition, check_ros2_topic, ros2_definition
from scanbatch.io.records import Chunk, Connection, Extra, RawMessage, SourceInfo, Table, Writer
from scanbatch.io.rosbag2.metadata import (
    COMPRESSED_SUFFIX,
    TopicEntry,
    bag_information,
    compression_mode,
    dump,
    write_metadata,
)
from scanbatch.io.rosbag2.sqlite_copy import FileAdoption, copy_table, same_schema, writing
from scanbatch.io.rosbag2.sqlite_database import SCHEMA, BagDatabase, Row
from scanbatch.io.rosbag2.sqlite_reader import SqliteTable, has_log


@dataclass
class _NewTopic:
    """A topic the input does not have (filtered scans, clouds): created in the bag when first written (or
    at close), after every copied topic, so that those keep the input's topic ids."""

    name: str
    type: str
    definition: Ros2Definition
    qos: str  # offered_qos_profiles as the input's storage holds it
    topic_id: int | None = None


Handle = int | _NewTopic  # a topic's id, or one not created yet


class Sqlite3BagWriter(Writer):
    """Writes a ROS 2 bag directory in sqlite3 storage, compressed like the input (or as --compression says:
    zstd message by message, rosbag2's message mode; per-file compression when the input has it).

    Messages are stored in blocks (one executemany each). This writer works in the caller's thread: on a worker
    thread, sqlite's many short releases of the GIL made both threads slower than one. The file copy of an
    adopted input database is the exception (see ``FileAdoption``).
    """

    kept_metadata: frozenset[str] | None = frozenset({"offered_qos_profiles", "topic_type_hash"})  # topics columns
    BLOCK = 512
    BLOCK_BYTES = 16 << 20  # a block is stored once it holds this many bytes, however few messages (large ones)
    HOLD = 64 << 20  # bytes of rows held back while an adopted input database is still being copied

    def __init__(self, directory: Path, source: SourceInfo, compression: str | None = None) -> None:
        self._mode = compression_mode(source, "sqlite3", compression)  # '', message or file
        directory.mkdir()
        self._directory = directory
        self._database = BagDatabase(directory / f"{directory.name}_0.db3")
        self._custom_data = dict(source.custom_data)
        self._zstd = zstandard.ZstdCompressor() if self._mode == "message" else None
        self._pending: list[Row] = []
        self._held = 0  # bytes in _pending
        self._mirrors: dict[int, int] = {}  # input connection id -> the output topic of the same topic
        self._entries: dict[int, TopicEntry] = {}  # topics.id -> its metadata.yaml entry
        self._types: set[str] = set()  # types with a row in message_definitions
        self._new_topics: list[_NewTopic] = []
        self._adoption: FileAdoption | None = None
        self._messages = 0  # written so far
        self.lost: list[tuple[str, int]] = []  # an adopted database found damaged: what could not be copied

    # -- topics ----------------------------------------------------------------------------------------

    def add_connection(self, like: Connection, topic: str) -> Handle:
        check_ros2_topic(like)
        new = _NewTopic(topic, like.msgtype, ros2_definition(like), like.metadata.get("offered_qos_profiles", ""))
        if topic != like.topic or like.id < 0:  # not a copy of an input topic (clouds have no input id)
            self._new_topics.append(new)
            return new
        self._send()
        topic_id = self._create(new)
        self._mirrors[like.id] = topic_id
        return topic_id

    def _create(self, topic: _NewTopic) -> int:
        """A topic with the input's definition text, type hash and QoS text as they are (never parsed)."""
        topic_id = len(self._entries) + 1
        definition = topic.definition
        row = (topic_id, topic.name, topic.type, "cdr", topic.qos, definition.type_hash)
        new_type = topic.type not in self._types and definition.encoding  # none for a type without definition:
        kept = (topic.type, definition.encoding, definition.text, definition.type_hash) if new_type else None
        with writing():
            self._database.add_topic(row, kept)
        if new_type:
            self._types.add(topic.type)  # rosbags cannot read a row of encoding '' (rosbag2's way)
        self._entries[topic_id] = TopicEntry(topic.name, topic.type, "cdr", topic.qos, definition.type_hash)
        return topic_id

    def _topic_id(self, handle: Handle) -> int:
        if isinstance(handle, _NewTopic):
            if handle.topic_id is None:
                handle.topic_id = self._create(handle)
            return handle.topic_id
        return handle

    # -- messages --------------------------------------------------------------------------------------

    def write(self, handle: Handle, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._messages += 1
        self._held += len(data)
        self._pending.append((self._topic_id(handle), log_time, data))
        if len(self._pending) >= self.BLOCK or self._held >= self.BLOCK_BYTES:
            self._send(force=False)

    def write_block(self, handle: Handle, like: list[RawMessage], payloads: np.ndarray) -> None:
        """Write one payload row (of a (messages, bytes) uint8 array) per message of ``like``, at their log times."""
        topic_id = self._topic_id(handle)
        self._messages += len(like)
        self._held += payloads.nbytes
        self._pending.extend((topic_id, m.log_time, p) for m, p in zip(like, payloads, strict=True))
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
            if self._zstd is not None:
                compress = self._zstd.compress
                block = [(topic_id, t, compress(bytes(data))) for topic_id, t, data in block]
            with writing():
                self._database.insert(block)

    def copy_extra(self, extra: Extra) -> str | None:
        """A sqlite3 bag keeps no attachments or metadata records; rosbag2's own description of an mcap-storage bag
        (its ``rosbag2`` metadata record) is what this bag's metadata table holds anew."""
        if extra.kind == "metadata" and extra.name == "rosbag2":
            return None
        return f"a ROS 2 bag in sqlite3 storage has no {extra.kind} records"

    def copy_chunk(self, chunk: Chunk) -> bool:
        return False  # a sqlite3 bag holds no chunks

    def copy_table(self, table: Table) -> bool:
        """Copy a whole uncompressed sqlite3 bag's messages: as a file copy when nothing was written yet and
        the topic ids agree, else inside sqlite; False when neither can be done: then the caller copies
        message by message, which also reads around damage."""
        if self._mode or not isinstance(table, SqliteTable) or not table.channel_ids <= self._mirrors.keys():
            return False
        targets = {table.storage_ids[i]: self._mirrors[i] for i in table.channel_ids}
        self._send()
        ids_agree = all(a == b for a, b in targets.items())
        every_row_mirrored = {topic_id for topic_id, *_ in table.spans} <= targets.keys()  # no rows of unlisted topics
        database = self._database
        adopt = ids_agree and every_row_mirrored and not has_log(table.db) and same_schema(table.db, SCHEMA)
        if self._messages == 0 and database.conn is None and adopt:
            self._adoption = FileAdoption(database, table.db, table.spans, targets)
            return True
        try:
            copy_table(database, table.db, table.spans, targets)
        except (sqlite3.Error, OSError):
            return False  # then message by message, which names what fails
        return True

    # -- the end ---------------------------------------------------------------------------------------

    def close(self) -> None:
        for topic in self._new_topics:
            self._topic_id(topic)  # a topic nothing was written on is in the bag all the same
        self._send()
        database = self._database
        for topic_id, entry in self._entries.items():
            entry.message_count = database.counts[topic_id]
        name = database.path.name + (COMPRESSED_SUFFIX if self._mode == "file" else "")
        compression = ("zstd", self._mode) if self._mode else ("", "")
        count = sum(database.counts.values())
        information = bag_information(
            list(self._entries.values()),
            [(name, count)],
            database.first,
            database.last,
            "sqlite3",
            compression,
            self._custom_data,
        )
        with writing():
            database.close(dump(information).strip())
            if self._mode == "file":
                self._compress_file()
            write_metadata(self._directory, information)

    def _compress_file(self) -> None:
        plain = self._database.path
        packed = plain.with_name(plain.name + COMPRESSED_SUFFIX)
        with plain.open("rb") as source, packed.open("wb") as target:
            zstandard.ZstdCompressor().copy_stream(source, target)
        os.unlink(plain)

    def abort(self) -> None:
        if self._adoption is not None:
            self._adoption.cancel()
        self._database.abort()
