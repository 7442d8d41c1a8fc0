"""Reading MCAP files and streams (ros1 or cdr messages): chunks travel whole, only scans are unpacked.

The reader yields each chunk as a ``McapChunk`` with its message index, so an MCAP writer can copy
it as it is (no decompression, no recompression) while the pipeline takes out only the scan
messages, found through the index. Channels are announced before the first chunk that uses them:
from the summary when the file has one, otherwise from the chunk's own records.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any, cast

import zstandard
from mcap.exceptions import DecoderNotFoundError, EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, DataEnd, Header, Message, MessageIndex, Metadata, Schema
from mcap.records import Chunk as ChunkRecord
from mcap.summary import Summary as McapSummary

from scanbatch.errors import DamagedInputError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, inflate_prefix, stored_limit
from scanbatch.io.magic import MCAP_MAGIC
from scanbatch.io.mcap.chunk import MESSAGE_OPCODE, McapChunk, McapNative
from scanbatch.io.mcap.stream import McapRecords, Oversized, ZeroFilled
from scanbatch.io.records import (
    MCAP,
    Connection,
    DamageLog,
    Extra,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    Summary,
    check_promised,
    zeros_from,
)

_INDEX_OPCODE = 0x07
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


def _definitions_in(content: bytes) -> list[Schema | Channel]:
    """The schema and channel records of a chunk's content, stepping over every other record by its length."""
    from io import BytesIO

    from mcap.data_stream import ReadDataStream

    found: list[Schema | Channel] = []
    offset, end = 0, len(content)
    while offset + 9 <= end:
        opcode, length = _RECORD_HEADER.unpack_from(content, offset)
        if offset + 9 + length > end or opcode == 0:
            break  # a record cut off at the end (salvaged chunks), or zeros where a record should start
        if opcode in (0x03, 0x04):
            stream = ReadDataStream(BytesIO(content[offset + 9 : offset + 9 + length]))
            found.append(Schema.read(stream) if opcode == 0x03 else Channel.read(stream))
        offset += 9 + length
    return found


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
        if opcode == MESSAGE_OPCODE:
            yield Message.read(stream, length), offset
        elif opcode == 0x03:
            yield Schema.read(stream), offset
        elif opcode == 0x04:
            yield Channel.read(stream), offset
        else:
            stream.read(length)


class McapReader(Reader):
    """Reads every record of an MCAP file or stream in file order; chunks come whole.

    A channel is announced once its schema is known, wherever the schema's record is (summary, data section,
    chunk) and whichever comes first, so that a file whose summary repeats its channels but not its schemas
    (mcap's ``Writer(repeat_schemas=False)``) is read as well as one that repeats both.
    ``damage``: a bag's shared log (the reader is then one of its storage files, named in each note);
    ``max_chunk``: the most a chunk may decompress to (--max-chunk-size, see scanbatch.io.inflate).
    """

    def __init__(
        self,
        stream: IO[bytes],
        path: str,
        strict: bool = False,
        damage: DamageLog | None = None,
        max_chunk: int = DEFAULT_MAX_CHUNK,
    ) -> None:
        self._stream = stream
        self.path = path
        self.max_chunk = max_chunk
        self.damage = damage or DamageLog(path, strict)
        self._in_bag = damage is not None  # then the bag names the file in each note and checks the counts
        self._where = f"{os.path.basename(path)}: " if self._in_bag else ""
        self.info = SourceInfo(family=MCAP, path=path, compression="", mcap_channels=True)
        self.schemas: dict[int, Schema] = {}
        self.connections: dict[int, Connection] = {}
        self._waiting: dict[int, Channel] = {}  # channels whose schema was not seen yet
        self._announced: list[Connection] = []
        self._salvaged: list[Schema | Channel | Message] = []  # whole records from a chunk the file cuts off
        self._data_ended = False  # the DataEnd record was read: every message is behind us
        self._ended = False  # the last record was read (or the rest could not be)
        self.promised: int | None = None  # the statistics' message count
        self._summary: McapSummary | None = None  # the file's summary section, when it has a readable one
        self.delivered = 0  # messages yielded, loose or in chunks
        _check_magic(stream, path)
        if stream.seekable():
            self._read_summary()
        size = self._size()  # no record is larger than the file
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
        self._summary = summary
        self.schemas.update(summary.schemas)
        self.info.channel_ids = frozenset(summary.channels)
        self.info.schema_ids = frozenset(summary.schemas)
        for channel in summary.channels.values():
            self._announce(channel)
        stats = summary.statistics
        listed = len(summary.channels) == stats.channel_count if stats is not None else bool(summary.channels)
        self.info.connections_first = listed and not self._waiting  # else chunks may hold more definitions
        if summary.statistics is not None:
            self.info.message_count = self.promised = summary.statistics.message_count
        if summary.chunk_indexes:
            self.info.compression = self.info.chunk_compression = summary.chunk_indexes[0].compression
        elif stats is None or stats.chunk_count:  # chunks the summary does not index: the first one says
            self.info.compression = self.info.chunk_compression = self._first_chunk_compression(start)

    def _first_chunk_compression(self, start: int, limit: int = 4096) -> str:
        """The compression of the first chunk among the first ``limit`` records ('' when none is found)."""
        stream, position = self._stream, start + len(MCAP_MAGIC)
        try:
            for _ in range(limit):
                stream.seek(position)
                head = stream.read(_RECORD_HEADER.size + 32)
                if len(head) < _RECORD_HEADER.size:
                    break
                opcode, length = _RECORD_HEADER.unpack_from(head)
                if opcode == 0x06 and len(head) == _RECORD_HEADER.size + 32:
                    (size,) = struct.unpack_from("<I", head, _RECORD_HEADER.size + 28)
                    return stream.read(min(size, 64)).decode("utf-8", "replace")
                if opcode == 0x0F:  # data end
                    break
                position += _RECORD_HEADER.size + length
        except (OSError, OverflowError, ValueError):
            pass
        finally:
            stream.seek(start)
        return ""

    # -- schemas and channels, in whatever order their records come ------------------------------------

    def _add_schema(self, schema: Schema) -> None:
        self.schemas.setdefault(schema.id, schema)
        for channel in [c for c in self._waiting.values() if c.schema_id == schema.id]:
            del self._waiting[channel.id]
            self._define(channel)

    def _announce(self, channel: Channel) -> None:
        if channel.id in self.connections or channel.id in self._waiting:
            return
        if channel.schema_id and channel.schema_id not in self.schemas:
            self._waiting[channel.id] = channel  # announced with its schema, once that is read
        else:
            self._define(channel)

    def _define(self, channel: Channel) -> None:
        connection = connection_of(channel, self.schemas.get(channel.schema_id))
        self.connections[channel.id] = connection
        self._announced.append(connection)

    def _settle(self, channel_ids: Iterable[int]) -> None:
        """Channels whose messages come now although their schema was never read: announced without it."""
        for channel_id in channel_ids:
            channel = self._waiting.pop(channel_id, None)
            if channel is not None:
                self.damage.note(
                    f"{self._where}channel {channel.topic} names schema {channel.schema_id}, which the file does not "
                    "hold",
                    "its messages are copied without a schema",
                    lost=False,
                )
                self._define(channel)

    # -- records ---------------------------------------------------------------------------------------

    def _next(self) -> Any:
        """The next record; at a cut-off or unreadable tail, a damage note and None (the end, from then on)."""
        skipped = False  # a chunk too large to read was passed over: its own indexes go with it
        while not self._ended:
            good = self._records.offset  # bytes consumed by the records read so far
            try:
                record = self._records.next()
            except Oversized as err:
                self.damage.note(
                    f"{self._where}{err} is larger than --max-chunk-size {format_size(self.max_chunk)}",
                    "its messages could not be read (raise --max-chunk-size to read it)",
                    lost=True,
                )
                skipped = True
                continue
            except _READ_ERRORS as err:
                self._ended = True
                self._note_tail(good, err)
                return None
            self._ended = record is None
            if not (skipped and isinstance(record, MessageIndex)):
                return record
        return None

    def _note_tail(self, good: int, err: BaseException) -> None:
        """What a read error after byte ``good`` cost: nothing past the data section, else the rest of the file."""
        if isinstance(err, ZeroFilled) and not self._data_ended:
            self._zero_tail(good)
            return
        reason = _explain(err)
        size = self._size()
        if self._data_ended or size == good:
            where = "the summary section" if self._data_ended else "the file"
            self.damage.note(
                f"{self._where}{where} is cut off or damaged after byte {good} ({reason})",
                "every message was read from the data section (nothing is lost)",
                lost=False,
            )
            return
        tail = f"the last {size - good} bytes" if size is not None else f"everything after byte {good}"
        self._salvaged = self._salvage(good)
        if self._salvaged:
            remedy = f"{len(self._salvaged)} whole records were recovered from the cut chunk, the rest is lost"
        else:
            remedy = f"{tail} could not be read"
        self.damage.note(f"{self._where}MCAP cut off or damaged after byte {good} ({reason})", remedy, lost=True)

    def _zero_tail(self, start: int) -> None:
        """Zeros where a record should start: a tail the file system zero-filled (power lost while recording),
        measured in blocks, never walked record by record."""
        size = self._size()
        zeros = zeros_from(self._stream, start) if size is not None else 0
        if size is not None and start + zeros == size:
            problem = f"MCAP ends in {zeros} zero bytes from byte {start} (never written: did the recorder lose power?)"
            self.damage.note(f"{self._where}{problem}", "every record before them was read", lost=True)
            return
        tail = f"its last {size - start} bytes" if size is not None else "everything after them"
        self.damage.note(
            f"{self._where}MCAP holds zeros at byte {start}, where a record should start",
            f"{tail} could not be read",
            lost=True,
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
            if isinstance(record, ChunkRecord):
                indexes = []
                while self._records.peek_opcode() == _INDEX_OPCODE:  # its indexes; the next chunk is not read yet
                    index = self._next()
                    if not isinstance(index, MessageIndex):
                        following = index
                        break
                    indexes.append(index)
                yield from self._chunk(record, indexes)
            elif isinstance(record, Schema):
                self._add_schema(record)
                yield from self._flush_announced()
            elif isinstance(record, Channel):
                self._announce(record)
                yield from self._flush_announced()
            elif isinstance(record, Message):
                yield from self._message(record)
            elif isinstance(record, Attachment):
                yield Extra(MCAP, "attachment", record.name, record)
            elif isinstance(record, Metadata):
                yield Extra(MCAP, "metadata", record.name, record)
            elif isinstance(record, DataEnd):
                self._data_ended = True
            record = following if following is not None else self._next()
        yield from self._salvaged_records()
        self._settle(list(self._waiting))  # channels without messages are originals too
        yield from self._flush_announced()
        if not self._in_bag:
            check_promised(self.damage, self.promised, self.delivered, "the file's statistics")

    def _message(self, record: Message) -> Iterator[Record]:
        if record.channel_id in self._waiting:
            self._settle([record.channel_id])
            yield from self._flush_announced()
        connection = self.connections.get(record.channel_id)
        if connection is None:
            raise DamagedInputError(f"{self.path}: message on channel {record.channel_id}, never defined")
        self.delivered += 1
        yield RawMessage(connection, record.log_time, record.publish_time, record.data, record.sequence)

    def _salvaged_records(self) -> Iterator[Record]:
        for item in self._salvaged:
            if isinstance(item, Schema):
                self._add_schema(item)
                yield from self._flush_announced()
            elif isinstance(item, Channel):
                self._announce(item)
                yield from self._flush_announced()
            elif item.channel_id in self.connections or item.channel_id in self._waiting:
                yield from self._message(item)

    def _chunk(self, record: ChunkRecord, indexes: list[MessageIndex]) -> Iterator[Record]:
        chunk = McapChunk(record, indexes, self.path, self.connections, max_chunk=self.max_chunk)
        if not self.info.compression:  # a file without chunk index: its chunks say
            self.info.compression = self.info.chunk_compression = record.compression
        # Without a summary that lists every channel, any chunk may hold a schema or channel record (even one
        # without messages, or one of a channel whose messages come in later chunks): look inside each.
        unsure = not self.info.connections_first
        if not indexes or unsure or not chunk.channel_ids <= self.connections.keys():
            try:
                found, definitions = (
                    _index_chunk(chunk.content()) if not indexes else ([], _definitions_in(chunk.content()))
                )
            except DamagedInputError as err:  # a chunk that does not decompress, with or without index: skipped
                self.damage.note(str(err), "its messages could not be read", lost=True)
                return
            except _READ_ERRORS as err:
                self.damage.note(
                    f"{self.path}: the records of an MCAP chunk are damaged ({_explain(err)})",
                    "its messages could not be read",
                    lost=True,
                )
                return
            for item in definitions:
                if isinstance(item, Schema):
                    self._add_schema(item)
                else:
                    self._announce(item)
            if not indexes:
                chunk.indexes = found
            self._settle(chunk.channel_ids)
            yield from self._flush_announced()
        self.delivered += chunk.message_count
        yield chunk

    def _flush_announced(self) -> Iterator[Connection]:
        announced, self._announced = self._announced, []
        yield from announced

    def summary(self) -> Summary | None:
        """Counts and times from the file's summary and message indexes (no chunk is decompressed); None for a
        stream, or a file whose summary does not list every channel."""
        if self._summary is None or not self.info.connections_first:
            return None
        from scanbatch.io.mcap.summary import summary_of

        return summary_of(Path(self.path), self._summary, list(self.connections.values()), self.max_chunk)

    def close(self) -> None:
        self._stream.close()


def _check_magic(stream: IO[bytes], path: str) -> None:
    """Refuse what is not MCAP before reading it: standard input redirected from a bag file and piped from one get
    the same words, and so does a FIFO or device."""
    if stream.seekable():
        start = stream.tell()
        head = stream.read(len(MCAP_MAGIC))
        stream.seek(start)
    else:
        head = cast(io.BufferedReader, stream).peek(len(MCAP_MAGIC))[: len(MCAP_MAGIC)]  # stdin, FIFOs: opened buffered
    if not head.startswith(MCAP_MAGIC):
        if path == "-" or not stream.seekable():
            what = "standard input" if path == "-" else "a pipe or device"
            raise UnreadableInputError(f"{path}: {what} must carry an MCAP stream (bags can only be read from files)")
        raise UnreadableInputError(f"{path}: not an MCAP file")


def _explain(err: BaseException) -> str:
    """A read error in the file's terms (never a Python library's internals)."""
    if isinstance(err, EndOfFile | EOFError):
        return "it ends in the middle of a record"
    if isinstance(err, MemoryError | OverflowError):
        return "a record states an impossible length"
    if isinstance(err, zstandard.ZstdError | zlib.error | RuntimeError):
        return "a chunk does not decompress"
    if "crc" in str(err).lower():
        return "a record fails its CRC check"
    if isinstance(err, McapError) and not isinstance(err, DecoderNotFoundError):
        return str(err)
    return "a record is malformed"


def connection_of(channel: Channel, schema: Schema | None) -> Connection:
    """The connection of an MCAP channel and its schema (None: the channel names none)."""
    return Connection(
        id=channel.id,
        topic=channel.topic,
        msgtype=schema.name if schema else "",
        encoding=channel.message_encoding,
        msgdef=schema.data.decode("utf-8", "replace") if schema else "",
        schema_encoding=schema.encoding if schema else "",
        metadata=dict(channel.metadata),
        native=McapNative(channel, schema),
    )
