"""Reading MCAP files and streams (ros1 or cdr messages): chunks travel whole, only scans are unpacked.

The reader yields each chunk as a ``McapChunk`` with its message index, so an MCAP writer can copy
it as it is (no decompression, no recompression) while the pipeline takes out only the scan
messages, found through the index. Channels are announced before the first chunk that uses them:
from the summary when the file has one, otherwise from the chunk's own records.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Header, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from scanbatch.errors import DamagedInputError
from scanbatch.io.recording import MCAP, Connection, Extra, RawMessage, Record, SourceInfo

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_OPCODE = 0x05
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_RECORD_HEADER = struct.Struct("<BQ")
_READ_ERRORS = (McapError, struct.error, EOFError, ValueError, KeyError, zlib.error, RuntimeError)


@dataclass
class McapChunk:
    """One input chunk: the record as read, its message indexes, and (on demand) its content."""

    record: Chunk
    indexes: list[MessageIndex]
    path: str
    connections: dict[int, Connection]  # the reader's, by channel id
    family: str = MCAP
    _content: bytes | None = field(default=None, repr=False)

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(index.channel_id for index in self.indexes if index.records)

    @property
    def message_count(self) -> int:
        return sum(len(index.records) for index in self.indexes)

    def content(self) -> bytes:
        """The decompressed records, checked against the chunk's CRC."""
        if self._content is None:
            try:
                stream, _ = get_chunk_data_stream(self.record, validate_crc=True)
            except _READ_ERRORS as err:
                raise DamagedInputError(f"{self.path}: damaged MCAP chunk: {err}") from None
            self._content = stream.read(self.record.uncompressed_size) if self.record.uncompressed_size else b""
        return self._content

    def messages(self) -> list[RawMessage]:
        """Every message of the chunk, in index order (log time, then position)."""
        return self.messages_of(self.channel_ids)

    def messages_of(self, channel_ids: Iterable[int]) -> list[RawMessage]:
        """The messages of some channels, taken straight from their offsets in the chunk."""
        connections = self.connections
        wanted = set(channel_ids)
        entries = sorted(
            (t, offset) for index in self.indexes if index.channel_id in wanted for t, offset in index.records
        )
        if not entries:
            return []
        content = self.content()
        out = []
        for _, offset in entries:
            try:
                opcode, length, channel, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(content, offset)
            except struct.error:
                raise DamagedInputError(f"{self.path}: message index points past the end of its chunk") from None
            if opcode != _MESSAGE_OPCODE or channel not in connections or offset + 9 + length > len(content):
                raise DamagedInputError(f"{self.path}: message index points at no message of channel {channel}")
            data = content[offset + _MESSAGE_HEADER.size : offset + 9 + length]
            out.append(RawMessage(connections[channel], log_time, publish_time, data, sequence))
        return out


def _index_chunk(content: bytes) -> tuple[list[MessageIndex], list[Schema | Channel]]:
    """Message indexes (and the schema/channel records) of a chunk whose file carries no index."""
    indexes: dict[int, MessageIndex] = {}
    definitions: list[Schema | Channel] = []
    for item, offset in _records_in(content):
        if isinstance(item, Message):
            indexes.setdefault(item.channel_id, MessageIndex(item.channel_id, [])).records.append(
                (item.log_time, offset)
            )
        elif isinstance(item, Schema | Channel):
            definitions.append(item)
    return list(indexes.values()), definitions


def _records_in(content: bytes) -> Iterator[tuple[Any, int]]:
    from io import BytesIO

    from mcap.data_stream import ReadDataStream

    stream = ReadDataStream(BytesIO(content))
    while stream.count < len(content):
        offset = stream.count
        opcode = stream.read1()
        length = stream.read8()
        if opcode == _MESSAGE_OPCODE:
            yield Message.read(stream, length), offset
        elif opcode == 0x03:
            yield Schema.read(stream), offset
        elif opcode == 0x04:
            yield Channel.read(stream), offset
        else:
            stream.read(length)


class McapReader:
    """Reads every record of an MCAP file or stream in file order; chunks come whole."""

    def __init__(self, stream: IO[bytes], path: str) -> None:
        self._stream = stream
        self.path = path
        self.info = SourceInfo(family=MCAP, path=path, compression="zstd")
        self.schemas: dict[int, Schema] = {}
        self.connections: dict[int, Connection] = {}
        self._announced: list[Connection] = []
        if stream.seekable():
            self._read_summary()
        self._records = iter(StreamReader(stream, emit_chunks=True).records)
        header = self._next()
        if not isinstance(header, Header):
            raise DamagedInputError(f"{path}: MCAP does not start with a header record")
        self.info.profile = header.profile

    def _read_summary(self) -> None:
        """Channels, schemas, message count and compression from the summary, when the file has one."""
        start = self._stream.tell()
        try:
            summary = make_reader(self._stream).get_summary()
        except Exception:  # no summary or a damaged one: the stream pass below finds everything
            summary = None
        finally:
            self._stream.seek(start)
        if summary is None:
            return
        self.schemas.update(summary.schemas)
        self.info.channel_ids = frozenset(summary.channels)
        for channel in summary.channels.values():
            self._announce(channel)
        if summary.statistics is not None:
            self.info.message_count = summary.statistics.message_count
        if summary.chunk_indexes:
            self.info.compression = summary.chunk_indexes[0].compression

    def _announce(self, channel: Channel) -> None:
        if channel.id not in self.connections:
            connection = _connection(channel, self.schemas.get(channel.schema_id))
            self.connections[channel.id] = connection
            self._announced.append(connection)

    def _next(self) -> Any:
        try:
            return next(self._records)
        except StopIteration:
            return None
        except _READ_ERRORS as err:
            raise DamagedInputError(f"{self.path}: unreadable MCAP data: {err or type(err).__name__}") from None

    def records(self) -> Iterator[Record]:
        yield from self._flush_announced()
        record = self._next()
        while record is not None:
            following = None
            if isinstance(record, Chunk):
                indexes = []
                while isinstance(following := self._next(), MessageIndex):
                    indexes.append(following)
                yield from self._chunk(record, indexes)
            elif isinstance(record, Schema):
                self.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                self._announce(record)
                yield from self._flush_announced()
            elif isinstance(record, Message):
                connection = self.connections.get(record.channel_id)
                if connection is None:
                    raise DamagedInputError(f"{self.path}: message on channel {record.channel_id}, never defined")
                yield RawMessage(connection, record.log_time, record.publish_time, record.data, record.sequence)
            elif isinstance(record, Attachment):
                yield Extra(MCAP, "attachment", record)
            elif isinstance(record, Metadata):
                yield Extra(MCAP, "metadata", record)
            record = following if following is not None else self._next()

    def _chunk(self, record: Chunk, indexes: list[MessageIndex]) -> Iterator[Record]:
        chunk = McapChunk(record, indexes, self.path, self.connections)
        if not indexes or not chunk.channel_ids <= self.connections.keys():
            found, definitions = _index_chunk(chunk.content())
            for item in definitions:
                if isinstance(item, Schema):
                    self.schemas.setdefault(item.id, item)
                else:
                    self._announce(item)
            if not indexes:
                chunk.indexes = found
            yield from self._flush_announced()
        yield chunk

    def _flush_announced(self) -> Iterator[Connection]:
        announced, self._announced = self._announced, []
        yield from announced

    def close(self) -> None:
        self._stream.close()


def _connection(channel: Channel, schema: Schema | None) -> Connection:
    return Connection(
        id=channel.id,
        topic=channel.topic,
        msgtype=schema.name if schema else "",
        encoding=channel.message_encoding,
        msgdef=schema.data.decode("utf-8", "replace") if schema else "",
        schema_encoding=schema.encoding if schema else "",
        metadata=dict(channel.metadata),
        native=(channel, schema),
    )
