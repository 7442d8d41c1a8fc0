"""What a ROS1 bag's index tells without reading its messages: per connection its count (the chunk info
records) and first and last log times (the index data of the chunks that hold it), and its first message, read
out of the chunk that holds it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from scanbatch.io.records import Connection, RawMessage, Summary, TopicCount
from scanbatch.io.rosbag1.chunk import Bag1Chunk, ChunkInfo


def summary_of(
    connections: dict[int, Connection], chunk_infos: list[ChunkInfo], chunk_at: Callable[[int], Bag1Chunk | None]
) -> Summary:
    """The Summary of an indexed bag from its connections and index (the chunks it needs are read with
    ``chunk_at``, by position, before the bag's records)."""
    chunks: dict[int, Bag1Chunk | None] = {}

    def chunk(position: int) -> Bag1Chunk | None:
        if position not in chunks:
            chunks[position] = chunk_at(position)
        return chunks[position]

    def times(info: ChunkInfo, conn: int) -> np.ndarray:
        found = chunk(info.position)
        entries = found.indexes.get(conn) if found is not None else None
        if entries is None:
            return np.empty(0, np.int64)
        return entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]

    def earliest(conn: int, holding: list[ChunkInfo]) -> tuple[int | None, ChunkInfo | None]:
        best: int | None = None
        where = None
        for info in sorted(holding, key=lambda i: i.start_ns):  # chunks may overlap in time
            if best is not None and info.start_ns > best:
                break
            found = times(info, conn)
            if len(found) and (best is None or int(found.min()) < best):
                best, where = int(found.min()), info
        return best, where

    def latest(conn: int, holding: list[ChunkInfo]) -> int | None:
        best: int | None = None
        for info in sorted(holding, key=lambda i: i.end_ns, reverse=True):
            if best is not None and info.end_ns < best:
                break
            found = times(info, conn)
            if len(found) and (best is None or int(found.max()) > best):
                best = int(found.max())
        return best

    counts: dict[str, TopicCount] = {}
    firsts: dict[int, ChunkInfo] = {}
    for conn, connection in connections.items():
        holding = [i for i in chunk_infos if i.counts.get(conn)]
        first, where = earliest(conn, holding) if holding else (None, None)
        if where is not None:
            firsts[conn] = where
        last = latest(conn, holding) if holding else None
        counts.setdefault(connection.topic, TopicCount()).add(sum(i.counts[conn] for i in holding), first, last)

    def first_message(topic: str) -> RawMessage | None:
        found: list[RawMessage] = []
        for conn, connection in connections.items():
            if connection.topic == topic and conn in firsts and (held := chunk(firsts[conn].position)) is not None:
                found += held.messages_of([conn])
        return min(found, key=lambda m: m.log_time, default=None)

    return Summary(list(connections.values()), counts, first_message)
