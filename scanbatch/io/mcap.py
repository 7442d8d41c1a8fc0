"""Reading MCAP files and streams (ros1 or cdr messages): chunks travel whole, only scans are unpacked.

The reader yields each chunk as a ``McapChunk`` with its message index, so an MCAP writer can copy
it as it is (no decompression, no recompression) while the pipeline takes out only the scan
messages, found through the index. Channels are announced before the first chunk that uses them:
from the summary when the file has one, otherwise from the chunk's own records.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Header, Message, MessageIndex, Metadata, Schema

from scanbatch.errors import DamagedInputError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, inflate, inflate_prefix, stored_limit
from scanbatch.io.mcap_stream import McapRecords, Oversized, ZeroFilled
from scanbatch.io.recording import MCAP, Connection, DamageLog, Extra, RawMessage, Record, SourceInfo, zeros_from

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_OPCODE = 0x05
_INDEX_OPCODE = 0x07
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_RECORD_HEADER = struct.Struct("<BQ")
# MemoryError too: a damaged length field can ask for terabytes.
_READ_ERRORS = (
    McapError,
    struct.error,
    EOFError,
    ValueError,
    KeyError,
    zlib.error,
    RuntimeError,
    MemoryError,
    OverflowError,
    zstandard.ZstdError,
)


@dataclass
class McapChunk:
    """One input chunk: the record as read, its message indexes, and (on demand) its content."""

    record: Chunk
    indexes: list[MessageIndex]
    path: str
    connections: dict[int, Connection]  # the reader's, by channel id
    family: str = MCAP
    bounded: bool = True
    max_chunk: int = DEFAULT_MAX_CHUNK  # --max-chunk-size: the most a chunk may decompress to
    _content: bytes | None = field(default=None, repr=False)
    _checked: bool = False  # its content decompressed and checked out (it may have been released since)

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(index.channel_id for index in self.indexes if index.records)

    @property
    def message_count(self) -> int:
        return sum(len(index.records) for index in self.indexes)

    @property
    def size(self) -> int:
        """Bytes this chunk holds in memory (its record, and its content once decompressed)."""
        return len(self.record.data) + (len(self._content) if self._content is not None else 0)

    def content(self) -> bytes:
        """The decompressed records, checked against the chunk's stated size and CRC (within --max-chunk-size)."""
        if self._content is None:
            record = self.record
            content = inflate(
                f"{self.path}: an MCAP chunk", record.compression, record.data, self.max_chunk, record.uncompressed_size
            )
            if record.uncompressed_crc and zlib.crc32(content) != record.uncompressed_crc:
                raise DamagedInputError(f"{self.path}: damaged MCAP chunk: its CRC does not match its content")
            self._content, self._checked = content, True
        return self._content

    def validate(self) -> None:
        if not self._checked:
            self.content()

    def release(self) -> None:
        """Forget the decompressed content (a chunk queued to be copied needs only its record)."""
        self._content = None

    def messages(self) -> list[RawMessage]:
        """Every message of the chunk, in file order."""
        return self.messages_of(self.channel_ids)

    def messages_of(self, channel_ids: Iterable[int]) -> list[RawMessage]:
        """The messages of some channels, taken straight from their offsets in the chunk."""
        connections = self.connections
        wanted = set(channel_ids)
        entries = sorted(offset for index in self.indexes if index.channel_id in wanted for _, offset in index.records)
        if not entries:
            return []
        content = self.content()
        if entries[-1] > len(content) - _MESSAGE_HEADER.size:
            raise DamagedInputError(f"{self.path}: message index points past the end of its chunk")
        out = []
        for offset in entries:
            opcode, length, channel, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(content, offset)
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
        if offset + 9 + length > len(content):
            raise EndOfFile()  # a record cut off at the end (salvaged chunks)
        if opcode == 0:
            raise ValueError(f"zeros at byte {offset} of its content, where a record should start")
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

    def __init__(self, stream: IO[bytes], path: str, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> None:
        self._stream = stream
        self.path = path
        self.max_chunk = max_chunk
        self.damage = DamageLog(path, strict)
        self.info = SourceInfo(family=MCAP, path=path, compression="zstd")
        self.schemas: dict[int, Schema] = {}
        self.connections: dict[int, Connection] = {}
        self._announced: list[Connection] = []
        self._salvaged: list[Schema | Channel | Message] = []  # whole records from a chunk the file cuts off
        self._ended = False  # the last record was read (or the rest could not be)
        if stream.seekable():
            self._read_summary()
        size = self._size()  # no record is larger than the file
        if not stream.seekable() and not stream.peek(len(MAGIC))[: len(MAGIC)].startswith(MAGIC):
            raise UnreadableInputError(
                f"{path}: {'standard input' if path == '-' else 'a pipe or device'} must carry an MCAP stream "
                "(bags can only be read from files)"
            )
        try:
            self._records = McapRecords(stream, size or 4 * 2**30, stored_limit(max_chunk))
            header = self._records.next()
        except _READ_ERRORS:
            header = None
        if not isinstance(header, Header):
            raise UnreadableInputError(f"{path}: not a readable MCAP file (no header record after the magic)")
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
        self.info.connections_first = True
        self.info.schema_ids = frozenset(summary.schemas)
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
        """The next record; at a cut-off or unreadable tail, a damage note and None (the end, from then on)."""
        skipped = False  # a chunk too large to read was passed over: its own indexes go with it
        while not self._ended:
            good = self._records.offset  # bytes consumed by the records read so far
            try:
                record = self._records.next()
            except Oversized as err:
                self.damage.note(
                    f"{err} is larger than --max-chunk-size {format_size(self.max_chunk)}",
                    "its messages could not be read (raise --max-chunk-size to read it)",
                    lost=True,
                )
                skipped = True
                continue
            except _READ_ERRORS as err:
                self._ended = True
                self._unreadable(good, err)
                return None
            self._ended = record is None
            if not (skipped and isinstance(record, MessageIndex)):
                return record
        return None

    def _unreadable(self, good: int, err: BaseException) -> None:
        """The record at byte ``good`` cannot be read: a zero-filled tail, or a file cut off or damaged there."""
        if isinstance(err, ZeroFilled):
            self._zero_tail(good)
            return
        reason = "it ends in the middle of a record" if isinstance(err, EndOfFile) else str(err or type(err).__name__)
        size = self._size()
        tail = f"the last {size - good} bytes" if size is not None else f"everything after byte {good}"
        self._salvaged = self._salvage(good)
        if self._salvaged:
            remedy = f"{len(self._salvaged)} whole records were recovered from the cut chunk, the rest is lost"
        else:
            remedy = f"{tail} could not be read"
        self.damage.note(f"MCAP cut off or damaged after byte {good} ({reason})", remedy, lost=True)

    def _zero_tail(self, start: int) -> None:
        """Zeros where a record should start: a tail the file system zero-filled (power lost while recording),
        measured in blocks, never walked record by record."""
        size = self._size()
        zeros = zeros_from(self._stream, start) if size is not None else 0
        if size is not None and start + zeros == size:
            problem = f"MCAP ends in {zeros} zero bytes from byte {start} (never written: did the recorder lose power?)"
            self.damage.note(problem, "every record before them was read", lost=True)
            return
        tail = f"its last {size - start} bytes" if size is not None else "everything after them"
        self.damage.note(
            f"MCAP holds zeros at byte {start}, where a record should start", f"{tail} could not be read", lost=True
        )

    def _salvage(self, offset: int) -> list[Schema | Channel | Message]:
        """The whole records at the start of a chunk the file cuts off (decompressing what is there, at most
        the chunk's stated size and --max-chunk-size)."""
        if not self._stream.seekable():
            return []
        try:
            self._stream.seek(offset)
            head = self._stream.read(9)
            if head[:1] != bytes([0x06]):  # not a chunk
                return []
            raw = head + self._stream.read(struct.unpack_from("<Q", head, 1)[0])  # at most the chunk, never the file
            stated = struct.unpack_from("<Q", raw, 25)[0]
            compression_size = struct.unpack_from("<I", raw, 37)[0]
            compression = raw[41 : 41 + compression_size].decode()
            data = memoryview(raw)[41 + compression_size + 8 :]
            content = inflate_prefix(compression, data, min(stated, self.max_chunk))
        except Exception:  # whatever is left is beyond repair
            return []
        saved = []
        with contextlib.suppress(Exception):  # stop at the first record that is not whole
            for item, _ in _records_in(content):
                saved.append(item)
        return saved

    def _size(self) -> int | None:
        try:
            return os.fstat(self._stream.fileno()).st_size if self._stream.seekable() else None
        except (OSError, ValueError):
            return None

    def records(self) -> Iterator[Record]:
        yield from self._flush_announced()
        record = self._next()
        while record is not None:
            following = None
            if isinstance(record, Chunk):
                indexes = []
                while self._records.peek_opcode() == _INDEX_OPCODE:  # its indexes; the next chunk is not read yet
                    index = self._next()
                    if not isinstance(index, MessageIndex):
                        following = index
                        break
                    indexes.append(index)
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
        yield from self._salvaged_records()

    def _salvaged_records(self) -> Iterator[Record]:
        for item in self._salvaged:
            if isinstance(item, Schema):
                self.schemas.setdefault(item.id, item)
            elif isinstance(item, Channel):
                self._announce(item)
                yield from self._flush_announced()
            elif item.channel_id in self.connections:
                yield RawMessage(
                    self.connections[item.channel_id], item.log_time, item.publish_time, item.data, item.sequence
                )

    def _chunk(self, record: Chunk, indexes: list[MessageIndex]) -> Iterator[Record]:
        chunk = McapChunk(record, indexes, self.path, self.connections, max_chunk=self.max_chunk)
        if not indexes or not chunk.channel_ids <= self.connections.keys():
            try:
                found, definitions = _index_chunk(chunk.content())
            except DamagedInputError as err:  # a chunk without index that does not decompress: the others still can
                self.damage.note(str(err), "its messages could not be read", lost=True)
                return
            except _READ_ERRORS as err:
                self.damage.note(
                    f"the records of an MCAP chunk are damaged ({err or type(err).__name__})",
                    "its messages could not be read",
                    lost=True,
                )
                return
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
