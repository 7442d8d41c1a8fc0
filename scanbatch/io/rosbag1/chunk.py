"""One ROS1 bag chunk as the reader yields it (header fields, stored data, per-connection index, content on
demand), a connection as stored, and a chunk as the bag's index describes it."""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from scanbatch.errors import DamagedInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, inflate
from scanbatch.io.records import Chunk, Connection, Native, RawMessage
from scanbatch.io.rosbag1.format import (
    COMPRESSORS,
    message_records,
    read_u32,
    record_at,
    record_prefix,
    ros_lz4_compress,
    time_ns,
)

# A damaged record shows as a missing or short field, or a field of the wrong kind.
FIELD_ERRORS = (KeyError, struct.error, ValueError, IndexError, UnicodeDecodeError, OverflowError)


def describe(err: BaseException) -> str:
    """A damaged record's fault in the bag's terms (never a Python library's internals)."""
    if isinstance(err, KeyError):
        return f"no {err.args[0]!r} field"
    if isinstance(err, struct.error | IndexError):
        return "a field is shorter than its type"
    if isinstance(err, UnicodeDecodeError):
        return "a name that is not UTF-8 text"
    if isinstance(err, OverflowError):
        return "a field states an impossible value"
    if str(err) in ("malformed record header", "record runs past the end of its chunk"):  # bag1_format's words
        return str(err)
    return "a malformed record"


@dataclass(frozen=True)
class ConnectionRecord(Native):
    """A connection as stored: its record header (conn, topic) and its connection header bytes."""

    conn: int
    topic: str
    header: bytes  # type, md5sum, message_definition, callerid, latching, ... as the recorder wrote them


@dataclass
class Bag1Chunk(Chunk):
    """One chunk as stored (header fields and compressed data) with its per-connection index."""

    fields: dict[str, bytes]
    data: bytes
    indexes: dict[int, np.ndarray]  # conn -> INDEX_ENTRY array (time, offset into the content)
    connections: dict[int, Connection]
    path: str
    max_chunk: int = DEFAULT_MAX_CHUNK  # --max-chunk-size: the most a chunk may decompress to
    _content: bytes | None = field(default=None, repr=False)
    _checked: bool = False  # its content decompressed (it may have been released since)
    taken: list[tuple[int, RawMessage]] = field(default_factory=list, repr=False)  # messages_of's, by offset

    @property
    def compression(self) -> str:
        return self.fields.get("compression", b"none").decode()

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(conn for conn, entries in self.indexes.items() if len(entries))

    @property
    def message_count(self) -> int:
        return sum(len(entries) for entries in self.indexes.values())

    @property
    def size(self) -> int:
        """Bytes this chunk holds in memory (its data, and its content once decompressed)."""
        return len(self.data) + (len(self._content) if self._content is not None else 0)

    def content(self) -> bytes:
        """The decompressed records, exactly the size the chunk states (within --max-chunk-size)."""
        if self._content is None:
            stated = self.fields.get("size")
            self._content = inflate(
                f"{self.path}: a {self.compression} chunk",
                self.compression,
                self.data,
                self.max_chunk,
                read_u32(stated) if stated is not None and len(stated) == 4 else None,
            )
            self._checked = True
        return self._content

    def validate(self) -> None:
        if not self._checked:
            self.content()

    def release(self) -> None:
        """Forget the decompressed content, unless copying needs it (lz4 frames ROS1 cannot read)."""
        if not self._needs_recompression():
            self._content = None

    def _needs_recompression(self) -> bool:
        return self.compression == "lz4" and self.data[4:5] != b"\x64"

    def messages(self) -> list[RawMessage]:
        return self.messages_of(self.channel_ids)

    def messages_of(self, connection_ids: Iterable[int]) -> list[RawMessage]:
        """The messages of some connections, in file order, found through the index."""
        wanted = [self.indexes[c]["offset"] for c in connection_ids if c in self.indexes]
        if not wanted:
            return []
        content = self.content()
        offsets = np.sort(np.concatenate(wanted))
        if (fast := message_records(content, offsets)) is not None and set(fast[0].tolist()) <= self.connections.keys():
            conns, times, starts, sizes = (a.tolist() for a in fast)
            out = [
                RawMessage(self.connections[c], t, t, content[a : a + n])
                for c, t, a, n in zip(conns, times, starts, sizes, strict=True)
            ]
            self.taken.extend(zip(offsets.tolist(), out, strict=True))  # the writer puts their twins after them
            return out
        out = []
        for offset in offsets.tolist():
            try:
                fields, start, size = record_at(content, offset)
                t = time_ns(fields["time"])
                out.append(RawMessage(self.connections[read_u32(fields["conn"])], t, t, content[start : start + size]))
            except (ValueError, KeyError, IndexError, struct.error) as err:
                raise DamagedInputError(f"{self.path}: chunk index points at no message ({describe(err)})") from None
            self.taken.append((offset, out[-1]))  # the writer puts their filtered twins after them
        return out

    def record_parts(self, compression: str | None = None) -> tuple[bytes, bytes]:
        """The chunk record as stored, except lz4 frames ROS1 cannot read, which are recompressed as roslz4's,
        and, given ``compression`` other than its own, recompressed with that (--compression).

        roslz4 reads only frames with independent blocks, a content checksum and no content size (FLG 0x64);
        rosbags writes lz4's defaults. The content (every message byte) is unchanged either way.
        """
        fields, data = self.fields, self.data
        if compression is not None and compression != self.compression:
            compress = COMPRESSORS[compression]
            data = compress(self.content()) if compress else self.content()
            fields = {**fields, "compression": compression.encode()}
        elif self._needs_recompression():
            data = ros_lz4_compress(self.content())
        return record_prefix(fields, len(data)), data


@dataclass(frozen=True)
class ChunkInfo:
    """A chunk as the bag's index describes it: where it starts, its time span, messages per connection."""

    position: int
    start_ns: int
    end_ns: int
    counts: dict[int, int]
