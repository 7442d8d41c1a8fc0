"""ROS 2 bags in mcap storage, read and written with scanbatch's own MCAP reader and writer.

Their storage files are MCAP files, so they are read as MCAP is read (chunks whole, schemas and channels
wherever their records are, every channel metadata key and QoS text as stored) and written as MCAP is
written (input chunks copied, attachments and metadata records kept), with a metadata.yaml beside them.
A bag compressed by rosbag2 per file is read from its files decompressed (see reader.py), one compressed
per message message by message.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.records import Channel, Metadata, Schema, Statistics

from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io.definitions import check_ros2_topic, ros2_definition
from scanbatch.io.inflate import inflate
from scanbatch.io.mcap.reader import McapChunk, McapNative, McapReader, connection_of
from scanbatch.io.mcap.writer import McapFileWriter
from scanbatch.io.records import (
    Chunk,
    Connection,
    DamageLog,
    Extra,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    Summary,
    Table,
    Writer,
    check_promised,
)
from scanbatch.io.rosbag2.metadata import TopicEntry, bag_information, compression_mode, dump, write_metadata

BAG_RECORD = "rosbag2"  # the metadata record rosbag2's mcap storage describes its bag with


class McapBagReader(Reader):
    """The storage files of one ROS 2 bag, read one after the other as one recording.

    Split files number their channels and schemas on their own: a channel of a later file that is one the
    bag already has (same topic, schema and metadata) is that connection; another takes the file's id if
    it is free, else a new one. A chunk is passed on whole when its channels keep their ids (rosbag2's
    splits do), else message by message; so is every chunk of a bag compressed message by message (rosbag2's
    message mode), whose messages are decompressed one by one, each within --max-chunk-size.
    """

    def __init__(
        self,
        files: list[Path],
        damage: DamageLog,
        info: SourceInfo,
        max_chunk: int,
        unpacked: tempfile.TemporaryDirectory[str] | None = None,
    ) -> None:
        """``info.message_count``: metadata.yaml's (None: without metadata.yaml, the files' statistics are
        checked); ``unpacked``: the temporary folder of files decompressed from per-file compression, removed on
        close."""
        self.damage = damage
        self.info = info
        self.max_chunk = max_chunk  # --max-chunk-size, for each file's reader
        self._files = files
        self._unpacked = unpacked
        self._promised = info.message_count  # metadata.yaml's
        self._skipped: dict[str, list[Any]] = {}  # message mode: topic -> [count, first reason] not decompressed
        self._inflate = info.compression_mode == "message"
        self._connections: dict[int, Connection] = {}  # the bag's, by id
        self._by_key: dict[tuple[object, ...], Connection] = {}
        self._schemas: dict[tuple[str, str, bytes], Schema] = {}  # (name, encoding, data) -> the bag's schema
        self._schema_ids: set[int] = set()
        self._first = self._open(files[0]) if files else None
        info.profile, info.storage, info.mcap_channels = "ros2", "mcap", True
        if self._first is not None:
            first = self._first.info
            info.chunk_compression = first.chunk_compression
            info.channel_ids, info.schema_ids = first.channel_ids, first.schema_ids
            info.connections_first = first.connections_first and len(files) == 1
            if info.message_count is None:
                info.message_count = first.message_count if len(files) == 1 else None

    def _open(self, file: Path) -> McapReader | None:
        try:
            stream = file.open("rb")
        except OSError as err:
            self.damage.note(f"{file.name}: cannot be opened ({err.strerror})", "its messages are lost", lost=True)
            return None
        try:
            return McapReader(stream, str(file), damage=self.damage, max_chunk=self.max_chunk)
        except ScanbatchError as err:
            stream.close()
            text = str(err).removeprefix(f"{file}: ")
            self.damage.note(f"{file.name}: {text}", "its messages are lost", lost=True)
            return None

    def records(self) -> Iterator[Record]:
        delivered: int = 0
        promised: int | None = 0
        for number, file in enumerate(self._files):
            reader = self._first if number == 0 else self._open(file)
            if reader is None:
                promised = None
                continue
            with reader:
                yield from self._file_records(reader)
            delivered += reader.delivered
            promised = None if promised is None or reader.promised is None else promised + reader.promised
            if not self.info.chunk_compression:
                self.info.chunk_compression = reader.info.chunk_compression
        self._note_skipped()
        counter = "metadata.yaml's message counts" if self._promised is not None else "the files' statistics"
        check_promised(self.damage, self._promised if self._promised is not None else promised, delivered, counter)

    def _file_records(self, reader: McapReader) -> Iterator[Record]:
        mapping: dict[int, Connection] = {}  # the file's channel id -> the bag's connection
        for record in reader.records():
            if isinstance(record, Connection):
                connection, new = self._adopt(record)
                mapping[record.id] = connection
                if new:
                    yield connection
            elif isinstance(record, RawMessage):
                yield from self._message(record._replace(connection=mapping[record.connection.id]))
            elif isinstance(record, McapChunk):
                if not self._inflate and _keeps_ids(record, reader, mapping):
                    record.connections = self._connections
                    yield record
                else:
                    for message in record.messages():
                        yield from self._message(message._replace(connection=mapping[message.connection.id]))
            else:
                yield record

    def _message(self, message: RawMessage) -> Iterator[RawMessage]:
        """A message as it is; in message mode decompressed (one that does not, within its allowance, is noted)."""
        if not self._inflate:
            yield message
            return
        topic = message.connection.topic
        try:
            data = inflate(f"a zstd message on {topic}", "zstd", message.data, self.max_chunk)
        except DamagedInputError as err:
            self._skipped.setdefault(topic, [0, str(err)])[0] += 1
            return
        yield message._replace(data=data)

    def _note_skipped(self) -> None:
        for topic, (count, first) in self._skipped.items():
            self.damage.note(
                f"{count} messages on {topic} do not decompress within their allowance ({first})",
                "they were left out",
                lost=True,
            )

    def _adopt(self, connection: Connection) -> tuple[Connection, bool]:
        """The bag's connection for a file's channel, and whether it is new."""
        native = connection.native
        assert isinstance(native, McapNative)  # a connection of scanbatch's MCAP reader
        channel = native.channel
        schema = self._schema(native.schema) if native.schema is not None else None
        schema_id = schema.id if schema is not None else 0
        key = (channel.topic, channel.message_encoding, schema_id, tuple(channel.metadata.items()))
        if key in self._by_key:
            return self._by_key[key], False
        channel_id = channel.id if channel.id not in self._connections else max(self._connections) + 1
        if channel_id > 0xFFFF:
            raise DamagedInputError(f"{self.info.path}: more channels than one MCAP file can number")
        ours = Channel(
            id=channel_id,
            schema_id=schema_id,
            topic=channel.topic,
            message_encoding=channel.message_encoding,
            metadata=channel.metadata,
        )
        adopted = connection_of(ours, schema)
        self._connections[channel_id] = self._by_key[key] = adopted
        return adopted, True

    def _schema(self, schema: Schema) -> Schema:
        key = (schema.name, schema.encoding, schema.data)
        if key not in self._schemas:
            schema_id = schema.id if schema.id not in self._schema_ids else max(self._schema_ids) + 1
            self._schemas[key] = dataclasses.replace(schema, id=schema_id) if schema_id != schema.id else schema
            self._schema_ids.add(schema_id)
        return self._schemas[key]

    def summary(self) -> Summary | None:
        """A one-file bag's: its file's summary, with metadata.yaml's count checked against it; None for split
        files or a bag compressed by rosbag2 (then read in full)."""
        if self._first is None or len(self._files) != 1 or self.info.compression_mode:
            return None
        found = self._first.summary()
        if found is not None:
            total = sum(count.messages for count in found.counts.values())
            check_promised(self.damage, self._promised, total, "metadata.yaml's message counts")
        return found

    def close(self) -> None:
        if self._first is not None:
            with contextlib.suppress(Exception):
                self._first.close()
        if self._unpacked is not None:
            self._unpacked.cleanup()


def _keeps_ids(chunk: McapChunk, reader: McapReader, mapping: dict[int, Connection]) -> bool:
    """Whether the chunk's channels (and their schemas) have the same ids in the bag as in their file."""
    for channel_id in chunk.channel_ids:
        ours, theirs = mapping[channel_id].native, reader.connections[channel_id].native
        assert isinstance(ours, McapNative) and isinstance(theirs, McapNative)
        if ours.channel.id != theirs.channel.id or ours.channel.schema_id != theirs.channel.schema_id:
            return False
    return True


class Rosbag2McapWriter(Writer):
    """A ROS 2 bag directory in mcap storage: ``<bag>_0.mcap`` as McapFileWriter writes MCAP (input chunks copied
    whole, schemas and channel metadata as the input has them, attachments and metadata records kept) with
    rosbag2's ``rosbag2`` metadata record, and metadata.yaml.

    The input's own ``rosbag2`` records describe the input bag: this bag's replaces them. A bag compressed
    per message or per file is written compressed the same way.
    """

    kept_metadata: frozenset[str] | None = None  # channel metadata holds every key

    def __init__(self, directory: Path, source: SourceInfo, compression: str | None = None) -> None:
        """``compression``: --compression (zstd: the chunks, as rosbag2's mcap plugin compresses; none: nothing);
        None: like the input."""
        directory.mkdir()
        self._directory = directory
        self._name = f"{directory.name}_0.mcap"
        mode = compression_mode(source, "mcap", compression)
        self._mode = mode if mode in ("file", "message") else ""  # rosbag2's own modes; "storage" is the chunks'
        chunks = None if compression is None else "zstd" if mode == "storage" else "none"
        self._custom_data = dict(source.custom_data)
        self._mcap = McapFileWriter(
            (directory / self._name).open("wb"), source, owns_stream=True, compression=chunks, profile="ros2"
        )
        self._mcap.closing_metadata = self._bag_record
        self._topics: dict[int, TopicEntry] = {}  # by channel id
        self._zstd = zstandard.ZstdCompressor() if self._mode == "message" else None
        self.lost = self._mcap.lost

    # -- connections -----------------------------------------------------------------------------------

    def add_connection(self, like: Connection, topic: str) -> int:
        check_ros2_topic(like)
        definition = ros2_definition(like)
        if not isinstance(like.native, McapNative):  # an MCAP channel keeps its schema; others get a ROS 2 one
            like = dataclasses.replace(like, msgdef=definition.text, schema_encoding=definition.encoding)
        handle = self._mcap.add_connection(like, topic)
        if handle not in self._topics:
            qos = like.metadata.get("offered_qos_profiles", "")
            self._topics[handle] = TopicEntry(topic, like.msgtype, "cdr", qos, definition.type_hash)
        return handle

    # -- messages --------------------------------------------------------------------------------------

    def write(self, handle: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        if self._zstd is not None:
            data = self._zstd.compress(data)
        self._mcap.write(handle, log_time, publish_time, data, sequence)

    def write_block(self, handle: int, like: list[RawMessage], payloads: np.ndarray) -> None:
        if self._zstd is None:
            self._mcap.write_block(handle, like, payloads)
            return
        for message, payload in zip(like, payloads, strict=True):
            self.write(handle, message.log_time, message.publish_time, payload.tobytes(), message.sequence)

    def copy_chunk(self, chunk: Chunk) -> bool:
        return self._zstd is None and self._mcap.copy_chunk(chunk)

    def copy_table(self, table: Table) -> bool:
        return False  # its storage is MCAP

    def copy_extra(self, extra: Extra) -> str | None:
        if extra.kind == "metadata" and extra.name == BAG_RECORD:
            return None  # the input bag's description: this bag's own replaces it
        return self._mcap.copy_extra(extra)

    # -- the end ---------------------------------------------------------------------------------------

    def _information(self, stats: Statistics) -> dict:
        for channel_id, topic in self._topics.items():
            topic.message_count = stats.channel_message_counts.get(channel_id, 0)
        name = self._name + (".zstd" if self._mode == "file" else "")
        compression = ("zstd", self._mode) if self._mode else ("", "")
        return bag_information(
            list(self._topics.values()),
            [(name, stats.message_count)],
            stats.message_start_time,
            stats.message_end_time,
            "mcap",
            compression,
            self._custom_data,
        )

    def _bag_record(self, stats: Statistics) -> Metadata:
        """Worker thread, once every message is written: rosbag2's description of the bag, inside the file."""
        return Metadata(name=BAG_RECORD, metadata={"serialized_metadata": dump(self._information(stats))})

    def close(self) -> None:
        self._mcap.close()
        if self._mode == "file":
            self._compress_file()
        write_metadata(self._directory, self._information(self._mcap.statistics))

    def _compress_file(self) -> None:
        plain = self._directory / self._name
        packed = plain.with_name(plain.name + ".zstd")
        with plain.open("rb") as source, packed.open("wb") as target:
            zstandard.ZstdCompressor().copy_stream(source, target)
        os.unlink(plain)

    def abort(self) -> None:
        self._mcap.abort()
