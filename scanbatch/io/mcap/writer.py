"""Writing MCAP from the mcap library's record types, with whole input chunks passed through.

The mcap library's Writer has no call for copying a chunk, so this module assembles the file from
its record classes: input chunks (and their message indexes) are written exactly as read, never
recompressed; new messages (the filtered scans, or messages of another family's input) go into
chunks of our own. Input channel and schema ids are kept, so copied chunks stay valid; new channels
take ids from the top of the range. Serialising, compressing and writing happen on one worker
thread, in order, so compression overlaps the filtering.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import struct
import threading
import zlib
from collections.abc import Callable, Sequence
from typing import IO, TYPE_CHECKING, cast

import lz4.frame  # type: ignore[import-untyped]
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.records import Chunk as ChunkRecord

from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io.magic import MCAP_MAGIC
from scanbatch.io.mcap.chunk import McapChunk, McapNative
from scanbatch.io.records import Chunk, Connection, Extra, RawMessage, SourceInfo, Table, Writer
from scanbatch.io.worker import WriteWorker
from scanbatch.version import __version__

if TYPE_CHECKING:
    from typing_extensions import Buffer

LIBRARY = f"scanbatch {__version__}"
CHUNK_SIZE = 4 * 1024 * 1024
_SCHEMA_ENCODING = {"ros1": "ros1msg", "cdr": "ros2msg"}
_MAX_ID = 0xFFFF
_CHUNK_FIELDS = struct.Struct("<QQQII")  # start, end, uncompressed size, uncompressed CRC, compression length


Compress = Callable[[bytes], bytes]
_SummaryRecord = Schema | Channel | Statistics | ChunkIndex | AttachmentIndex | MetadataIndex


def _compressor(compression: str) -> Compress | None:
    if compression == "zstd":
        # Level 1: on scan data it compresses 2.3x faster than the library's level 3 for a 0.5% larger file.
        return zstandard.ZstdCompressor(level=1).compress
    if compression == "lz4":
        return lz4.frame.compress
    return None


def _chunk_compression(source: SourceInfo) -> str:
    """Like the input's chunks when it has MCAP chunks (known by the time a chunk of new messages is finished,
    which follows the input chunks its scans came from); zstd (the MCAP default) for a bag's messages."""
    if source.mcap_channels and source.chunk_compression in ("zstd", "lz4", ""):
        return source.chunk_compression
    return "zstd"


class _CountingStream:
    """Counts what is written: offsets for the indexes, and pipes (stdout) cannot ``tell()``."""

    def __init__(self, raw: IO[bytes]) -> None:
        self.raw = raw
        self.position = 0

    def write(self, data: bytes) -> None:
        self.raw.write(data)
        self.position += len(data)


@functools.lru_cache(maxsize=64)
def _message_dtype(size: int) -> np.dtype:
    """An MCAP message record with a payload of ``size`` bytes, packed."""
    return np.dtype(
        [
            ("opcode", "u1"),
            ("length", "<u8"),
            ("channel", "<u2"),
            ("sequence", "<u4"),
            ("log_time", "<u8"),
            ("publish_time", "<u8"),
            ("data", "u1", (size,)),
        ]
    )


class _NewChunk:
    """The content of a chunk being filled with new messages, and its message index.

    Message records are packed here directly (the field layout of mcap.records.Message): building a
    Message object per filtered scan costs more than everything else the writer does for it.
    """

    _HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time

    def __init__(self) -> None:
        self.parts: list[bytes | np.ndarray] = []  # message records, joined once when the chunk is finished
        self.size = 0
        self.index: dict[int, list[tuple[int, int]]] = {}
        self.start, self.end = 0, 0

    def add(self, channel: int, log_time: int, publish_time: int, data: bytes, sequence: int) -> None:
        if not self.index:
            self.start = self.end = log_time
        self.start, self.end = min(self.start, log_time), max(self.end, log_time)
        self.index.setdefault(channel, []).append((log_time, self.size))
        header = self._HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel, sequence, log_time, publish_time)
        self.parts += (header, data)
        self.size += len(header) + len(data)

    def add_block(self, channel: int, like: list[RawMessage], payloads: np.ndarray) -> None:
        """One message record per payload row, all packed at once (same layout as ``add``)."""
        count, size = payloads.shape
        records = np.empty(count, _message_dtype(size))
        records["opcode"] = Opcode.MESSAGE
        records["length"] = 22 + size
        records["channel"] = channel
        records["sequence"] = [m.sequence for m in like]
        log_times = [m.log_time for m in like]
        records["log_time"] = log_times
        records["publish_time"] = [m.publish_time for m in like]
        records["data"] = payloads
        first = self.size
        if not self.index:
            self.start = self.end = log_times[0]
        self.start, self.end = min(self.start, *log_times), max(self.end, *log_times)
        offsets = range(first, first + count * records.itemsize, records.itemsize)
        self.index.setdefault(channel, []).extend(zip(log_times, offsets, strict=True))
        self.parts.append(records)
        self.size += records.nbytes

    def content(self) -> bytes | memoryview:
        """The chunk's records, joined (a chunk of one block of new scans, a wide scan's: a view, not a copy)."""
        # numpy arrays are buffers (numpy's stubs say so from Python 3.12 on)
        if len(self.parts) == 1 and isinstance(self.parts[0], np.ndarray):
            return memoryview(cast("Buffer", self.parts[0].view(np.uint8)))
        return b"".join(cast("list[Buffer]", self.parts))


class McapFileWriter(Writer):
    """Writes an MCAP file: copied input chunks plus chunks of new messages, then a full summary."""

    kept_metadata: frozenset[str] | None = None  # channel metadata holds every key

    def __init__(
        self,
        stream: IO[bytes],
        source: SourceInfo,
        owns_stream: bool,
        compression: str | None = None,
        profile: str | None = None,
    ) -> None:
        """``profile``: the header's (default: the input's)."""
        self._raw = stream
        self._owns_stream = owns_stream
        self._out = _CountingStream(stream)
        self._source = source
        # --compression: every chunk, copied ones recompressed where they differ (their content unchanged).
        # Else like the input's chunks when it has some, copied chunks as they are (decided when the first chunk
        # of new messages is finished); zstd (the MCAP default) for a bag's.
        self._recompress = compression is not None
        self._compression: str | None = None if compression is None else "" if compression == "none" else compression
        self._compress = _compressor(self._compression) if self._compression is not None else None
        self._mirror = source.mcap_channels  # input ids are kept; new channels count down from the top
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}
        self._new_channels: dict[tuple, int] = {}  # (topic, encoding, schema id, metadata) -> new channel id
        self._new_channel_ids: set[int] = set()
        self._new_schema_ids: set[int] = set()
        self._input_ids = source.channel_ids
        self._input_schema_ids = source.schema_ids
        self._chunk = _NewChunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._stats = Statistics(0, 0, {}, 0, 0, 0, 0, 0, 0)
        self._stats_lock = threading.Lock()
        self.lost: list[tuple[str, int]] = []  # copied chunks found damaged (left out) on the worker, and their sizes
        self._worker = WriteWorker("mcap-writer")
        # Called on the worker once every message is written: a metadata record to end the data section with.
        self.closing_metadata: Callable[[Statistics], Metadata] | None = None
        header = Header(source.profile if profile is None else profile, LIBRARY)
        self._emit(header.write, magic=True)

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the stream so far (what a reader of stdout has, once they are flushed)."""
        return self._out.position

    # -- connections -------------------------------------------------------------------------------

    def add_connection(self, like: Connection, topic: str) -> int:
        native = like.native if isinstance(like.native, McapNative) else None
        if native is not None and self._mirror and topic == native.channel.topic:
            channel, schema = native.channel, native.schema
            if channel.id in self._channels and channel.id not in self._new_channel_ids:
                return channel.id
            if channel.id in self._new_channel_ids:
                raise ScanbatchError(
                    f"MCAP stream: channel id {channel.id} of {topic} arrived after scanbatch gave it to a new "
                    "channel; run on the file instead of a stream"
                )
            if schema is not None:
                self._add_schema(schema)
            self._add_channel(channel)
            return channel.id
        schema_id = self._schema_for(like, native)
        metadata = dict(native.channel.metadata) if native else dict(like.metadata)
        encoding = native.channel.message_encoding if native else like.encoding
        key = (topic, encoding, schema_id, tuple(sorted(metadata.items())))
        if key not in self._new_channels:  # input connections alike (one topic, several publishers) share one
            channel_id = self._new_id()
            self._add_channel(
                Channel(id=channel_id, topic=topic, message_encoding=encoding, metadata=metadata, schema_id=schema_id)
            )
            self._new_channels[key] = channel_id
        return self._new_channels[key]

    def _schema_for(self, like: Connection, native: McapNative | None) -> int:
        if native is not None:  # an input MCAP channel: its schema keeps its id (0: none)
            if native.schema is None:
                return 0
            self._add_schema(native.schema)
            return native.schema.id
        encoding = like.schema_encoding or (_SCHEMA_ENCODING.get(like.encoding, "") if like.msgdef else "")
        key = (like.msgtype, encoding, like.msgdef.encode())
        if key not in self._schema_ids:
            name, encoding, data = key
            schema = Schema(id=self._new_id(schema=True), data=data, encoding=encoding, name=name)
            self._schema_ids[key] = schema.id
            self._add_schema(schema, new=True)
        return self._schema_ids[key]

    def _new_id(self, schema: bool = False) -> int:
        """An id for a new channel (or schema) that no input channel (schema) has or will have: with input ids
        kept, counted down from the top of the range, else up from 1."""
        used, taken, new = (
            (self._schemas, self._input_schema_ids, self._new_schema_ids)
            if schema
            else (self._channels, self._input_ids, self._new_channel_ids)
        )
        start = max(new, default=_MAX_ID + 1) - 1 if self._mirror else max(new, default=0) + 1
        step = -1 if self._mirror else 1
        candidate = start
        while candidate in used or candidate in taken:
            candidate += step
        if not 0 < candidate <= _MAX_ID:
            raise ScanbatchError(f"too many MCAP {'schemas' if schema else 'channels'}")
        new.add(candidate)
        return candidate

    def _add_schema(self, schema: Schema, new: bool = False) -> None:
        if not new and schema.id in self._new_schema_ids:
            raise ScanbatchError(
                f"MCAP stream: schema id {schema.id} arrived after scanbatch gave it to a new schema; "
                "run on the file instead of a stream"
            )
        if schema.id not in self._schemas:
            self._schemas[schema.id] = schema
            self._emit(schema.write)

    def _add_channel(self, channel: Channel) -> None:
        self._channels[channel.id] = channel
        self._emit(channel.write)

    # -- messages and chunks ------------------------------------------------------------------------

    def write(self, handle: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._chunk.add(handle, log_time, publish_time, data, sequence)
        self._count(handle, 1, log_time, log_time)
        if self._chunk.size >= CHUNK_SIZE:
            self._finish_chunk()

    def write_block(self, handle: int, like: list[RawMessage], payloads: np.ndarray) -> None:
        self._chunk.add_block(handle, like, payloads)
        times = [m.log_time for m in like]
        self._count(handle, len(like), min(times), max(times))
        if self._chunk.size >= CHUNK_SIZE:
            self._finish_chunk()

    def copy_chunk(self, chunk: Chunk) -> bool:
        """Write an input chunk as it is; False when it is not an MCAP chunk whose channels were all kept with
        their ids."""
        if not isinstance(chunk, McapChunk) or not self._mirror:
            return False
        if not chunk.channel_ids <= self._channels.keys() - self._new_channel_ids:
            return False
        chunk.release()  # its content, if it was read, is not needed to copy it
        self._worker.submit(lambda: self._copy(chunk), chunk.size)
        return True

    def _copy(self, chunk: McapChunk) -> None:
        """Worker thread: check a copied chunk (it may not have been read), then write it as it is, or leave a
        damaged one out, so that readers checking CRCs (Foxglove) still open the output."""
        try:
            chunk.validate()
        except DamagedInputError as err:
            self.lost.append(
                (f"{err}: its {chunk.message_count} messages were left out of the output", chunk.message_count)
            )
            return
        record = chunk.record
        if self._compression is not None and self._recompress and record.compression != self._compression:
            content = chunk.content()
            data = self._compress(content) if self._compress else content
            record = dataclasses.replace(record, compression=self._compression, data=data)
        for index in chunk.indexes:
            if index.records:
                self._count(index.channel_id, len(index.records), record.message_start_time, record.message_end_time)
        self._write_chunk(record, chunk.indexes)

    def _count(self, channel_id: int, n: int, start: int, end: int) -> None:
        with self._stats_lock:  # new messages are counted on the main thread, copied ones on the worker
            self._count_locked(channel_id, n, start, end)

    def _count_locked(self, channel_id: int, n: int, start: int, end: int) -> None:
        stats = self._stats
        stats.message_start_time = start if stats.message_count == 0 else min(stats.message_start_time, start)
        stats.message_end_time = max(stats.message_end_time, end)
        stats.message_count += n
        stats.channel_message_counts[channel_id] = stats.channel_message_counts.get(channel_id, 0) + n

    def _finish_chunk(self) -> None:
        builder = self._chunk
        if not builder.index:
            return
        content, start, end = builder.content(), builder.start, builder.end
        indexes = [MessageIndex(channel_id=channel, records=records) for channel, records in builder.index.items()]
        self._chunk = _NewChunk()

        if self._compression is None:
            self._compression = _chunk_compression(self._source)
            self._compress = _compressor(self._compression)
        compression, compress = self._compression, self._compress

        def job() -> None:
            data = compress(content) if compress else content  # type: ignore[arg-type]  # a view of new records
            record = ChunkRecord(
                compression=compression,
                data=cast(bytes, data),  # written as it is: a view needs no copy
                message_end_time=end,
                message_start_time=start,
                uncompressed_crc=zlib.crc32(content),
                uncompressed_size=len(content),
            )
            self._write_chunk(record, indexes)

        self._worker.submit(job, 2 * len(content))

    def _write_chunk(self, record: ChunkRecord, indexes: list) -> None:
        """Worker thread: a chunk record, its message indexes, and its entry for the summary.

        The record's fields are packed as mcap.records.Chunk.write does, but its data is written straight
        from the input's bytes: passing it through a RecordBuilder would copy every chunk twice.
        """
        compression = record.compression.encode()
        fields = _CHUNK_FIELDS.pack(
            record.message_start_time,
            record.message_end_time,
            record.uncompressed_size,
            record.uncompressed_crc,
            len(compression),
        )
        body = len(fields) + len(compression) + 8 + len(record.data)
        chunk_start = self._out.position
        self._out.write(
            struct.pack("<BQ", Opcode.CHUNK, body) + fields + compression + struct.pack("<Q", len(record.data))
        )
        self._out.write(record.data)
        chunk_length = 9 + body
        builder = RecordBuilder()
        offsets = {}
        for index in indexes:
            if index.records:
                offsets[index.channel_id] = self._out.position + builder.count
                index.write(builder)
        index_bytes = builder.end()
        self._out.write(index_bytes)
        self._chunk_indexes.append(
            ChunkIndex(
                chunk_length=chunk_length,
                chunk_start_offset=chunk_start,
                compression=record.compression,
                compressed_size=len(record.data),
                message_end_time=record.message_end_time,
                message_index_length=len(index_bytes),
                message_index_offsets=offsets,
                message_start_time=record.message_start_time,
                uncompressed_size=record.uncompressed_size,
            )
        )

    @property
    def statistics(self) -> Statistics:
        """What was written (complete once ``close`` returns)."""
        return self._stats

    def copy_table(self, table: Table) -> bool:
        return False  # no family with tables stores MCAP

    def copy_extra(self, extra: Extra) -> str | None:
        record = extra.native
        if not isinstance(record, Attachment | Metadata):
            return f"an MCAP file has no place for a {extra.family} {extra.kind} record"
        if isinstance(record, Attachment):
            self._stats.attachment_count += 1

            def index(offset: int, length: int) -> None:
                self._attachment_indexes.append(
                    AttachmentIndex(
                        offset=offset,
                        length=length,
                        log_time=record.log_time,
                        create_time=record.create_time,
                        data_size=len(record.data),
                        name=record.name,
                        media_type=record.media_type,
                    )
                )
        else:
            self._stats.metadata_count += 1

            def index(offset: int, length: int) -> None:
                self._metadata_indexes.append(MetadataIndex(offset, length, record.name))

        self._emit(record.write, indexed=index)
        return None

    def _write_closing_metadata(self) -> None:
        """Worker thread: the ``closing_metadata`` record, with its index entry."""
        assert self.closing_metadata is not None
        record = self.closing_metadata(self._stats)
        self._stats.metadata_count += 1
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._metadata_indexes.append(MetadataIndex(self._out.position, len(data), record.name))
        self._out.write(data)

    # -- plumbing -----------------------------------------------------------------------------------

    def _emit(self, write_record, magic: bool = False, indexed=None) -> None:
        """Serialise one record on the worker, after everything submitted before it."""

        def job() -> None:
            if magic:
                self._out.write(MCAP_MAGIC)
            builder = RecordBuilder()
            write_record(builder)
            data = builder.end()
            offset = self._out.position
            self._out.write(data)
            if indexed is not None:
                indexed(offset, len(data))

        self._worker.submit(job)

    def close(self) -> None:
        self._finish_chunk()
        self._worker.submit(self._write_summary)
        self._worker.finish()
        self._raw.flush()
        if self._owns_stream:
            self._raw.close()

    def _write_summary(self) -> None:
        """Worker thread: data end, the summary (schemas, channels, statistics, indexes), footer."""
        if self.closing_metadata is not None:
            self._write_closing_metadata()
        builder = RecordBuilder()
        DataEnd(0).write(builder)
        self._out.write(builder.end())
        stats = self._stats
        stats.schema_count, stats.channel_count = len(self._schemas), len(self._channels)
        stats.chunk_count = len(self._chunk_indexes)
        # counted from two threads: sorted, so the same input always gives the same bytes
        stats.channel_message_counts = dict(sorted(stats.channel_message_counts.items()))
        summary_start = self._out.position
        groups: list[
            tuple[int, Sequence[Schema | Channel | Statistics | ChunkIndex | AttachmentIndex | MetadataIndex]]
        ] = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        offsets = []
        for opcode, records in groups:
            start = builder.count
            for record in records:
                record.write(builder)
            if records:
                offsets.append(SummaryOffset(opcode, summary_start + start, builder.count - start))
        offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        footer_head = RecordBuilder()
        Footer(summary_start, offset_start, 0).write(footer_head)
        crc = zlib.crc32(footer_head.end()[:-4], zlib.crc32(summary))
        Footer(summary_start, offset_start, crc).write(builder)
        self._out.write(summary + builder.end() + MCAP_MAGIC)

    def abort(self) -> None:
        self._worker.cancel()
        with contextlib.suppress(Exception):
            if self._owns_stream:
                self._raw.close()
            else:
                self._raw.flush()
