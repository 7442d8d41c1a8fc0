"""``scanbatch info`` without reading every message: per topic its count and first and last log times, from
what each family keeps for that (an MCAP file's summary and message indexes, a ROS1 bag's index, a ROS 2
bag's storage files), and a way to read just a scan topic's first message."""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import takewhile
from pathlib import Path
from typing import BinaryIO

import numpy as np

from scanbatch.errors import DamagedInputError
from scanbatch.io import MCAP, ROSBAG1, Connection, RawMessage, Reader

FirstMessage = Callable[[str], RawMessage | None]  # a topic -> its first message by log time
_MESSAGE_INDEX = struct.Struct("<BQHI")  # opcode, record length, channel id, records length


@dataclass
class TopicCount:
    """One topic as a summary tells it (several storage files add up)."""

    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, messages: int, first_ns: int | None, last_ns: int | None) -> None:
        self.messages += messages
        if first_ns is not None:
            self.first_ns = first_ns if self.first_ns is None else min(self.first_ns, first_ns)
        if last_ns is not None:
            self.last_ns = last_ns if self.last_ns is None else max(self.last_ns, last_ns)


Summary = tuple[dict[str, TopicCount], list[Connection], FirstMessage]


def summary_counts(reader: Reader) -> Summary | None:
    """Per topic counts and times, the connections, and a reader of first messages; None when the recording
    keeps no usable summary (then the caller reads every message)."""
    info = reader.info
    if not info.connections_first:  # no index: only a full pass knows the topics
        return None
    connections = list(takewhile(lambda r: isinstance(r, Connection), reader.records()))
    by_topic = {c.topic: c for c in connections}
    if info.family == MCAP:
        found = _mcap_counts(Path(info.path), by_topic)
    elif info.family == ROSBAG1:
        found = _bag1_counts(reader, by_topic)
    else:
        found = _bag2_counts(Path(info.path), info.compression_mode, by_topic)
    if found is None:
        return None
    counts, first = found
    return counts, connections, first


# -- MCAP ------------------------------------------------------------------------------------------------


def _mcap_counts(path: Path, by_topic: dict[str, Connection]) -> tuple[dict[str, TopicCount], FirstMessage] | None:
    """From the summary: counts (statistics) and, through the message indexes of each channel's first and last
    chunk, its first and last log times. No chunk is decompressed."""
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except Exception:  # a damaged summary: the full pass reports it
            return None
        if summary is None or summary.statistics is None:
            return None
        chunks = summary.chunk_indexes
        if summary.statistics.message_count and not chunks:  # unchunked: no index holds per-topic times
            return None
        counts: dict[str, TopicCount] = {}
        for channel_id, channel in summary.channels.items():
            count = summary.statistics.channel_message_counts.get(channel_id, 0)
            holding = [c for c in chunks if channel_id in c.message_index_offsets]
            first = last = None
            if count and holding:
                first_chunk = min(holding, key=lambda c: c.message_start_time)
                last_chunk = max(holding, key=lambda c: c.message_end_time)
                firsts = _index_times(stream, first_chunk.message_index_offsets[channel_id])
                lasts = _index_times(stream, last_chunk.message_index_offsets[channel_id])
                first = int(firsts.min()) if len(firsts) else None
                last = int(lasts.max()) if len(lasts) else None
            if count and (first is None or last is None):  # its first or last chunk's index lists none of them
                return None
            counts.setdefault(channel.topic, TopicCount()).add(count, first, last)
    return counts, lambda topic: _mcap_first(path, by_topic[topic])


def _index_times(stream: BinaryIO, offset: int) -> np.ndarray:
    """The log times of one MCAP message index record (none when the record is not one: a damaged file, whose
    full pass says what is wrong)."""
    stream.seek(offset)
    head = stream.read(_MESSAGE_INDEX.size)
    if len(head) < _MESSAGE_INDEX.size:
        return np.empty(0, "<u8")
    opcode, _, _, length = _MESSAGE_INDEX.unpack(head)
    data = stream.read(length) if opcode == 0x07 and length % 16 == 0 else b""
    entries = np.frombuffer(data if len(data) == length else b"", dtype=[("log_time", "<u8"), ("offset", "<u8")])
    return entries["log_time"]


def _mcap_first(path: Path, connection: Connection) -> RawMessage | None:
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        try:
            for _, _, message in make_reader(stream).iter_messages(topics=[connection.topic], log_time_order=True):
                return RawMessage(connection, message.log_time, message.publish_time, message.data, message.sequence)
        except Exception:  # a damaged chunk: the full pass finds and names it
            raise DamagedInputError(f"{path}: the first message of {connection.topic} cannot be read") from None
    return None


# -- ROS1 bags -------------------------------------------------------------------------------------------


def _bag1_counts(reader: Reader, by_topic: dict[str, Connection]) -> tuple[dict[str, TopicCount], FirstMessage]:
    """From the index: counts per chunk and connection; a connection's first and last log times from the index
    data of its first and last chunk."""
    infos = reader.chunk_infos
    chunks: dict[int, object] = {}

    def chunk(position: int):
        if position not in chunks:
            chunks[position] = reader.chunk_at(position)
        return chunks[position]

    counts: dict[str, TopicCount] = {}
    topics = {c.id: c.topic for c in reader.connections.values()}
    for conn, topic in topics.items():
        holding = [i for i in infos if i.counts.get(conn)]
        first = last = None
        if holding:
            first = _bag1_times(chunk(min(holding, key=lambda i: i.start_ns).position), conn, min)
            last = _bag1_times(chunk(max(holding, key=lambda i: i.end_ns).position), conn, max)
        counts.setdefault(topic, TopicCount()).add(sum(i.counts.get(conn, 0) for i in holding), first, last)

    def first_message(topic: str) -> RawMessage | None:
        conns = {c for c, t in topics.items() if t == topic}
        holding = [i for i in infos if conns & i.counts.keys()]
        if not holding:
            return None
        found = chunk(min(holding, key=lambda i: i.start_ns).position)
        messages = found.messages_of(conns) if found is not None else []
        return min(messages, key=lambda m: m.log_time, default=None)

    return counts, first_message


def _bag1_times(chunk, conn: int, pick: Callable[[Iterable[int]], int]) -> int | None:
    entries = chunk.indexes.get(conn) if chunk is not None else None
    if entries is None or not len(entries):
        return None
    return int(pick(entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]))


# -- ROS 2 bags ------------------------------------------------------------------------------------------


def _bag2_counts(
    path: Path, compression_mode: str, by_topic: dict[str, Connection]
) -> tuple[dict[str, TopicCount], FirstMessage] | None:
    """Per storage file: a .db3's counts and times by one query over its messages table (no payload read), an
    .mcap's from its summary. A bag compressed by rosbag2 (file or message mode) is read in full instead."""
    from scanbatch.io.rosbag2.reader import storage_files

    if compression_mode:
        return None
    files = storage_files(path) if path.is_dir() else [path]
    counts: dict[str, TopicCount] = {}
    for file in files:
        if file.suffix == ".mcap":
            found = _mcap_counts(file, by_topic)
            if found is None:
                return None
            for topic, count in found[0].items():
                counts.setdefault(topic, TopicCount()).add(count.messages, count.first_ns, count.last_ns)
            continue
        try:
            rows = _query(file, _SQL_COUNTS)
        except sqlite3.Error:
            return None
        for topic, n, first, last in rows:
            counts.setdefault(topic, TopicCount()).add(n, first, last)

    def first_message(topic: str) -> RawMessage | None:
        found = []
        for file in files:
            if file.suffix == ".mcap":
                message = _mcap_first(file, by_topic[topic])
                found += [message] if message is not None else []
            else:
                found += [RawMessage(by_topic[topic], t, t, bytes(d)) for t, d in _query(file, _SQL_FIRST, (topic,))]
        return min(found, key=lambda m: m.log_time, default=None)

    return counts, first_message


_SQL_COUNTS = (
    "SELECT t.name, COUNT(*), MIN(m.timestamp), MAX(m.timestamp) FROM messages m JOIN topics t ON m.topic_id = t.id "
    "GROUP BY t.name"
)
_SQL_FIRST = (
    "SELECT m.timestamp, m.data FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = ? "
    "ORDER BY m.timestamp LIMIT 1"
)


def _query(db: Path, sql: str, args: tuple = ()) -> list[tuple]:
    from scanbatch.io.rosbag2.sqlite_copy import read_only

    connection = read_only(db)
    try:
        return connection.execute(sql, args).fetchall()
    finally:
        connection.close()
