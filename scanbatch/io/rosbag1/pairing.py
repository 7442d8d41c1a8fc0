"""ROS1 lz4 chunks that hold scans, held back until their filtered scans can be written beside the originals.

lz4 finds repeats only within 64 KB. A filtered scan written right after its original (as `rosbag record
--lz4` records a laser_filters node's output, or the C++ rosbag API writing both) costs a few bytes per
changed beam; in a chunk of its own it costs its full size again, which made scanbatch's lz4 outputs
about 1.9x those of ROS1's own tools. So a copied chunk holding scans waits until its scans are filtered,
and is then written with each filtered scan after its original: every original record's bytes stay as
they were, only their offsets move (the chunk's index is rewritten to match) and the chunk is compressed
anew.

A chunk is ready once every scan taken from it has been answered, or the pipeline has moved past it on
that connection (scans are filtered in file order, so a scan answered from a later chunk means an earlier
one was dropped by the chain or could not be decoded). Held chunks stay in file order and are bounded by
``HOLD`` bytes: past that the oldest goes as it is, and the filtered scans still to come for it go into
chunks of their own, as without pairing.
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scanbatch.io.records import RawMessage

if TYPE_CHECKING:
    from scanbatch.io.rosbag1.chunk import Bag1Chunk
from scanbatch.io.rosbag1.format import INDEX_ENTRY

_U32 = struct.Struct("<I")
HOLD = 32 << 20  # bytes of held chunk content (and the scans taken from it)


@dataclass
class HeldChunk:
    """A copied chunk waiting for its filtered scans, and the records to put after its originals."""

    seq: int
    chunk: Bag1Chunk
    waiting: dict[int, int]  # input connection -> its scans in the chunk not answered yet
    size: int
    added: list[tuple[int, int, int, bytes]] = field(default_factory=list)  # (after offset, conn, time, record)
    connections: list[bytes] = field(default_factory=list)  # connection records the chunk introduces
    registered: list[int] = field(default_factory=list)  # ids of its scans in the lookup


class Pairing:
    """Which held chunk each scan came from, and when a held chunk is ready to be written."""

    def __init__(self, sources: set[int], hold: int | None = None) -> None:
        self.sources = sources  # input connections with a filtered twin
        self.hold = HOLD if hold is None else hold
        self._held: deque[HeldChunk] = deque()
        self._where: dict[int, tuple[RawMessage, HeldChunk, int]] = {}  # id(scan) -> (scan, chunk, offset)
        self._past: dict[int, int] = {}  # input connection -> seq of the latest chunk one of its scans was answered in
        self._seq = 0
        self._bytes = 0

    @property
    def holding(self) -> bool:
        return bool(self._held)

    def wants(self, chunk) -> bool:
        """Hold this chunk: it has scans to pair, or held chunks before it keep the file's order."""
        return bool(self._held) or bool(chunk.channel_ids & self.sources)

    def hold_chunk(self, chunk) -> None:
        waiting: dict[int, int] = {}
        held = HeldChunk(self._seq, chunk, waiting, 2 * len(chunk.content()))
        self._seq += 1
        for offset, message in chunk.taken:
            conn = message.connection.id
            if conn in self.sources:
                waiting[conn] = waiting.get(conn, 0) + 1
                self._where[id(message)] = (message, held, offset)
                held.registered.append(id(message))
        self._held.append(held)
        self._bytes += held.size

    def place(self, messages: list[RawMessage], conn: int, records: np.ndarray, connection_record: bytes) -> list[int]:
        """Put each filtered scan's record (a row of ``records``) after its original, where that waits in a held
        chunk; return the positions of those that do not (they go into a chunk of their own). The connection
        record goes with the first one placed in a chunk, the first time the connection is written."""
        rest = []
        first = True
        where, past = self._where, self._past
        for i, message in enumerate(messages):
            found = where.pop(id(message), None)  # ids are safe keys: the lookup keeps its scans alive
            if found is None:
                rest.append(i)
                continue
            _, held, offset = found
            held.added.append((offset, conn, message.log_time, records[i]))
            if first and connection_record:
                held.connections.append(connection_record)
                first = False
            source = message.connection.id
            held.waiting[source] -= 1
            if past.get(source, -1) < held.seq:
                past[source] = held.seq
        return rest

    def ready(self, force: bool = False) -> Iterator[HeldChunk]:
        """The held chunks that can be written now, oldest first (all of them with ``force``)."""
        while self._held:
            front = self._held[0]
            done = all(n == 0 or self._past.get(conn, -1) > front.seq for conn, n in front.waiting.items())
            if not (done or force or self._bytes > self.hold):
                return
            self._held.popleft()
            self._bytes -= front.size
            for key in front.registered:
                self._where.pop(key, None)
            yield front

    def clear(self) -> None:
        self._held.clear()
        self._where.clear()


def merged(held: HeldChunk) -> tuple[bytes, dict[int, np.ndarray]]:
    """The chunk's content with each added record after its original, and the index entries to match.

    Connection records the chunk introduces come first; every original record keeps its bytes and its
    order, moved by what was inserted before it."""
    chunk = held.chunk
    content = chunk.content()
    head = b"".join(held.connections)
    added = sorted(held.added, key=lambda a: a[0])  # stable: several after one original keep their order
    ends = np.array([_record_end(content, offset) for offset, *_ in added], np.int64)
    sizes = np.array([len(record) for *_, record in added], np.int64)
    parts: list = [head]
    start = 0
    for end, (_, _, _, record) in zip(ends.tolist(), added, strict=True):
        parts += [content[start:end], record]
        start = end
    parts.append(content[start:])
    inserted = np.concatenate([[0], np.cumsum(sizes)])  # bytes inserted before the k-th insertion point
    indexes: dict[int, np.ndarray] = {}
    for conn, entries in chunk.indexes.items():
        moved = np.array(entries, dtype=INDEX_ENTRY)
        before = np.searchsorted(ends, moved["offset"].astype(np.int64), side="right")
        moved["offset"] = moved["offset"].astype(np.int64) + len(head) + inserted[before]
        indexes[conn] = moved
    positions = len(head) + ends + inserted[:-1]
    by_conn: dict[int, list[int]] = {}
    for k, (_, conn, _, _) in enumerate(added):
        by_conn.setdefault(conn, []).append(k)
    for conn, ks in by_conn.items():
        times = np.array([added[k][2] for k in ks], np.int64)
        entries = np.empty(len(ks), INDEX_ENTRY)
        entries["sec"], entries["nsec"] = np.divmod(times, 1_000_000_000)
        entries["offset"] = positions[ks]
        indexes[conn] = entries
    return b"".join(parts), indexes


def _record_end(content: bytes, offset: int) -> int:
    """Where the record at ``offset`` of chunk content ends (header length, header, data length, data)."""
    (header,) = _U32.unpack_from(content, offset)
    (data,) = _U32.unpack_from(content, offset + 4 + header)
    return offset + 8 + header + data
