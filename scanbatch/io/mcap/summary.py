"""What an MCAP file's summary tells without reading its messages: per topic its count (statistics) and first
and last log times (the message indexes of the chunks that hold it), and its first message, read out of the one
chunk that holds it (decompressed within --max-chunk-size and checked, as the reader does)."""

from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import BinaryIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Chunk as ChunkRecord
from mcap.records import ChunkIndex, MessageIndex
from mcap.summary import Summary as McapSummary

from scanbatch.errors import DamagedInputError
from scanbatch.io.inflate import stored_limit
from scanbatch.io.mcap.chunk import McapChunk
from scanbatch.io.records import Connection, RawMessage, Summary, TopicCount

_MESSAGE_INDEX = struct.Struct("<BQHI")  # opcode, record length, channel id, records length
_RECORD_HEADER = struct.Struct("<BQ")
_CHUNK_OPCODE, _INDEX_OPCODE = 0x06, 0x07


def summary_of(path: Path, summary: McapSummary, connections: list[Connection], max_chunk: int) -> Summary | None:
    """The Summary of the MCAP file at ``path`` from its parsed summary section; None when it cannot tell (no
    statistics, messages outside chunks, an index that lists none of a channel's messages)."""
    stats = summary.statistics
    if stats is None or (stats.message_count and not summary.chunk_indexes):
        return None  # unchunked: no index holds per-topic times
    counts: dict[str, TopicCount] = {}
    firsts: dict[int, ChunkIndex] = {}  # channel id -> the chunk holding its first message
    with path.open("rb") as stream:
        for channel_id, channel in summary.channels.items():
            count = stats.channel_message_counts.get(channel_id, 0)
            holding = [c for c in summary.chunk_indexes if channel_id in c.message_index_offsets]
            first = last = None
            if count and holding:
                first, firsts[channel_id] = _earliest(stream, holding, channel_id)
                last = _latest(stream, holding, channel_id)
            if count and (first is None or last is None):  # its chunks' indexes list none of its messages
                return None
            counts.setdefault(channel.topic, TopicCount()).add(count, first, last)
    by_topic: dict[str, list[Connection]] = {}
    for connection in connections:
        by_topic.setdefault(connection.topic, []).append(connection)

    def first_message(topic: str) -> RawMessage | None:
        found = [
            message
            for connection in by_topic.get(topic, [])
            if connection.id in firsts
            and (message := _first_of(path, firsts[connection.id], connection, max_chunk)) is not None
        ]
        return min(found, key=lambda m: m.log_time, default=None)

    return Summary(connections, counts, first_message)


def _earliest(stream: BinaryIO, holding: list[ChunkIndex], channel_id: int) -> tuple[int | None, ChunkIndex]:
    """A channel's first log time and the chunk holding it: chunks in the order they start, until one starts
    after the earliest time found (chunks may overlap in time)."""
    best: int | None = None
    where = holding[0]
    for chunk in sorted(holding, key=lambda c: c.message_start_time):
        if best is not None and chunk.message_start_time > best:
            break
        times = _index_times(stream, chunk.message_index_offsets[channel_id])
        if len(times) and (best is None or int(times.min()) < best):
            best, where = int(times.min()), chunk
    return best, where


def _latest(stream: BinaryIO, holding: list[ChunkIndex], channel_id: int) -> int | None:
    best: int | None = None
    for chunk in sorted(holding, key=lambda c: c.message_end_time, reverse=True):
        if best is not None and chunk.message_end_time < best:
            break
        times = _index_times(stream, chunk.message_index_offsets[channel_id])
        if len(times) and (best is None or int(times.max()) > best):
            best = int(times.max())
    return best


def _index_times(stream: BinaryIO, offset: int) -> np.ndarray:
    """The log times of one message index record (none when the record is not one: a damaged file, whose full
    pass says what is wrong)."""
    stream.seek(offset)
    head = stream.read(_MESSAGE_INDEX.size)
    if len(head) < _MESSAGE_INDEX.size:
        return np.empty(0, "<u8")
    opcode, _, _, length = _MESSAGE_INDEX.unpack(head)
    data = stream.read(length) if opcode == _INDEX_OPCODE and length % 16 == 0 else b""
    entries = np.frombuffer(data if len(data) == length else b"", dtype=[("log_time", "<u8"), ("offset", "<u8")])
    return entries["log_time"]


def _first_of(path: Path, chunk: ChunkIndex, connection: Connection, max_chunk: int) -> RawMessage | None:
    """The connection's first message by log time in ``chunk``, read as the reader reads chunks."""

    try:
        with path.open("rb") as stream:
            record = _record_at(stream, chunk.chunk_start_offset, _CHUNK_OPCODE, max_chunk)
            index = _record_at(stream, chunk.message_index_offsets[connection.id], _INDEX_OPCODE, max_chunk)
            if not isinstance(record, ChunkRecord) or not isinstance(index, MessageIndex):
                raise ValueError("not a chunk and its message index")
            found = McapChunk(record, [index], str(path), {connection.id: connection}, max_chunk=max_chunk)
            messages = found.messages_of([connection.id])
    except (
        OSError,
        ValueError,
        EOFError,
        struct.error,
        McapError,
        DamagedInputError,
    ):  # the full pass names the damage
        raise DamagedInputError(f"{path}: the first message of {connection.topic} cannot be read") from None
    return min(messages, key=lambda m: m.log_time, default=None)


def _record_at(stream: BinaryIO, offset: int, opcode: int, max_chunk: int) -> ChunkRecord | MessageIndex:
    stream.seek(offset)
    head = stream.read(_RECORD_HEADER.size)
    if len(head) < _RECORD_HEADER.size or head[0] != opcode:
        raise ValueError(f"no record of opcode {opcode} at byte {offset}")
    length = _RECORD_HEADER.unpack(head)[1]
    if length > stored_limit(max_chunk):
        raise ValueError(f"a record of {length} bytes at byte {offset}")
    body = stream.read(length)
    if len(body) < length:
        raise EOFError
    data = ReadDataStream(io.BytesIO(body))
    return ChunkRecord.read(data) if opcode == _CHUNK_OPCODE else MessageIndex.read(data)
