"""ROS1 bag v2.0 files (uncompressed, bz2 or lz4 chunks): read record by record, chunks copied whole.

The reader walks the file in order instead of through its index, so it also reads bags that are not
indexed (a ``.bag.active`` left behind) or whose index is damaged, and it yields each chunk with its
index data so the writer can copy it byte for byte; only chunks holding scans are decompressed.
rosbags.rosbag1 cannot do either (it needs the index and re-serialises every message); it remains
the independent reader in the tests.
"""

from __future__ import annotations

import contextlib
import functools
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

from scanbatch.errors import DamagedInputError, ScanbatchError, UnreadableInputError
from scanbatch.io.bag1_format import (
    BAG_HEADER_SIZE,
    COMPRESSORS,
    INDEX_ENTRY,
    MAGIC,
    OP_BAG_HEADER,
    OP_CHUNK,
    OP_CHUNK_INFO,
    OP_CONNECTION,
    OP_INDEX,
    OP_MESSAGE,
    ZeroRecord,
    build_header,
    build_record,
    message_records,
    op_of,
    parse_header,
    read_exactly,
    read_head,
    read_u32,
    record_at,
    record_prefix,
    records_in,
    ros_lz4_compress,
    time_bytes,
    time_ns,
    u32,
    u64,
)
from scanbatch.io.bag1_pairing import HeldChunk, Pairing, merged
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, inflate, stored_limit
from scanbatch.io.recording import (
    ROSBAG1,
    Connection,
    DamageLog,
    Extra,
    RawMessage,
    Record,
    SourceInfo,
    check_promised,
    zeros_from,
)
from scanbatch.io.worker import WriteWorker

CHUNK_THRESHOLD = 768 * 1024  # rosbag record's default chunk size
# A damaged record shows as a missing or short field, or a field of the wrong kind.
_FIELD_ERRORS = (KeyError, struct.error, ValueError, IndexError, UnicodeDecodeError, OverflowError)


def _describe(err: BaseException) -> str:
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
class ConnectionRecord:
    """A connection as stored: its record header (conn, topic) and its connection header bytes."""

    conn: int
    topic: str
    header: bytes  # type, md5sum, message_definition, callerid, latching, ... as the recorder wrote them


def _connection(record: ConnectionRecord) -> Connection:
    fields = parse_header(record.header)
    text = {name: value.decode("utf-8", "replace") for name, value in fields.items()}
    metadata = {name: text[name] for name in ("callerid", "latching") if name in text}
    return Connection(
        id=record.conn,
        topic=record.topic,
        msgtype=text.get("type", ""),
        encoding="ros1",
        msgdef=text.get("message_definition", ""),
        schema_encoding="ros1msg",
        digest=text.get("md5sum", ""),
        metadata=metadata,
        native=record,
    )


@dataclass
class Bag1Chunk:
    """One chunk as stored (header fields and compressed data) with its per-connection index."""

    fields: dict[str, bytes]
    data: bytes
    indexes: dict[int, np.ndarray]  # conn -> INDEX_ENTRY array (time, offset into the content)
    connections: dict[int, Connection]
    path: str
    family: str = ROSBAG1
    bounded: bool = True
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
    def span(self) -> tuple[int, int] | None:
        entries = [e for e in self.indexes.values() if len(e)]
        if not entries:
            return None
        times = np.concatenate([e["sec"].astype(np.int64) * 10**9 + e["nsec"] for e in entries])
        return int(times.min()), int(times.max())

    @property
    def counts(self) -> dict[int, int]:
        return {conn: len(entries) for conn, entries in self.indexes.items() if len(entries)}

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
                raise DamagedInputError(f"{self.path}: chunk index points at no message ({_describe(err)})") from None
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


def _index_content(content: bytes) -> tuple[dict[int, np.ndarray], list[ConnectionRecord]]:
    """Index entries and connection records of a chunk whose bag has no index data for it."""
    entries: dict[int, list[tuple[int, int, int]]] = {}
    found = []
    for fields, start, size, offset in records_in(content):
        op = op_of(fields)
        if op == OP_MESSAGE:
            sec, nsec = divmod(time_ns(fields["time"]), 1_000_000_000)
            entries.setdefault(read_u32(fields["conn"]), []).append((sec, nsec, offset))
        elif op == OP_CONNECTION:
            found.append(
                ConnectionRecord(read_u32(fields["conn"]), fields["topic"].decode(), content[start : start + size])
            )
    return {conn: np.array(items, dtype=INDEX_ENTRY) for conn, items in entries.items()}, found


class Rosbag1Reader:
    """Reads a ROS1 bag in file order: connections first (from the index when there is one), then chunks."""

    def __init__(self, path: Path, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> None:
        self.path = str(path)
        self.max_chunk = max_chunk
        self._file: BinaryIO = path.open("rb")
        self.damage = DamageLog(self.path, strict)
        self._chunk_positions: list[int] = []  # from the index: where to pick up after a damaged record
        self._promised: int | None = None  # messages the index counts
        self.chunk_infos: list[ChunkInfo] = []  # from the index: each chunk's place, time span and counts
        self.connections: dict[int, Connection] = {}
        self._announced: list[Connection] = []
        try:
            self._open()
        except _FIELD_ERRORS as err:
            self._file.close()
            raise UnreadableInputError(f"{self.path}: the bag header or index is damaged ({_describe(err)})") from None
        except BaseException:
            self._file.close()
            raise

    def _open(self) -> None:
        if self._file.read(len(MAGIC)) != MAGIC:  # nothing of it can be read: not a recording (exit 3)
            raise UnreadableInputError(f"{self.path}: not a ROS1 bag v2.0")
        try:
            fields, size = read_head(self._file, self.path)
        except (EOFError, DamagedInputError):
            raise UnreadableInputError(f"{self.path}: the bag header is cut off or damaged") from None
        if op_of(fields) != OP_BAG_HEADER:
            raise UnreadableInputError(f"{self.path}: the bag header record is missing")
        self._size = os.fstat(self._file.fileno()).st_size
        self._data_start = self._file.tell() + size
        self._index_pos = int.from_bytes(fields.get("index_pos", b""), "little")
        # The data section ends where the index begins, even when the index itself cannot be read.
        self._data_end = self._index_pos if 0 < self._index_pos <= os.fstat(self._file.fileno()).st_size else 0
        self.info = SourceInfo(family=ROSBAG1, path=self.path)
        self._delivered = 0  # messages yielded, loose or in chunks
        if self._data_end:
            self._read_index(read_u32(fields["conn_count"]), read_u32(fields["chunk_count"]))
        elif self._index_pos:
            self.damage.note(
                f"the bag header places its index at byte {self._index_pos}, past the end of the file (cut off?)",
                "the chunks were read one by one instead",
                lost=False,
            )
        else:
            self.damage.note(
                "the bag is not indexed (a recording that was not closed)", "read chunk by chunk", lost=False
            )
        self.info.compression = self._first_compression()

    def _read_index(self, conn_count: int, chunk_count: int) -> None:
        """Connections and message count from the index section at the end."""
        self._file.seek(self._index_pos)
        records = []
        try:
            for _ in range(conn_count + chunk_count):
                fields, size = read_head(self._file, self.path)
                records.append((fields, read_exactly(self._file, size)))
        except (EOFError, DamagedInputError):
            self.damage.note(
                "the index section is cut off or damaged", "the chunks were read one by one instead", lost=False
            )
            return
        count = 0
        for fields, data in records:
            if op_of(fields) == OP_CONNECTION:
                self._announce(ConnectionRecord(read_u32(fields["conn"]), fields["topic"].decode(), data))
            elif op_of(fields) == OP_CHUNK_INFO:
                pairs = np.frombuffer(data, "<u4").reshape(-1, 2)
                count += int(pairs[:, 1].sum())
                position = int.from_bytes(fields["chunk_pos"], "little")
                self._chunk_positions.append(position)
                counts = {int(conn): int(n) for conn, n in pairs.tolist()}
                self.chunk_infos.append(
                    ChunkInfo(position, time_ns(fields["start_time"]), time_ns(fields["end_time"]), counts)
                )
        self.info.message_count = self._promised = count
        spans = [(c.start_ns, c.end_ns) for c in self.chunk_infos if sum(c.counts.values())]
        if spans:
            self.info.first_ns, self.info.last_ns = min(s for s, _ in spans), max(e for _, e in spans)
        self.info.channel_ids = frozenset(self.connections)
        self.info.connections_first = True

    def _first_compression(self) -> str:
        self._file.seek(self._data_start)
        try:
            fields, _ = read_head(self._file, self.path)
        except (EOFError, DamagedInputError):
            return ""
        compression = fields.get("compression", b"none").decode() if op_of(fields) == OP_CHUNK else "none"
        return "" if compression == "none" else compression

    def _announce(self, record: ConnectionRecord) -> None:
        if record.conn not in self.connections:
            connection = _connection(record)
            self.connections[record.conn] = connection
            self._announced.append(connection)

    def _flush(self) -> Iterator[Connection]:
        announced, self._announced = self._announced, []
        yield from announced

    def records(self) -> Iterator[Record]:
        try:
            yield from self._records()
        except _FIELD_ERRORS as err:
            where = self._file.tell()
            self.damage.note(
                f"a damaged record near byte {where} ({_describe(err)})",
                "the records before it were read, the rest could not be",
                lost=True,
            )
        check_promised(self.damage, self._promised, self._delivered, "the bag's index records")

    def _records(self) -> Iterator[Record]:
        yield from self._flush()
        self._file.seek(self._data_start)
        record = self._next_record()
        while record is not None:
            fields, data = record
            record = self._next_record()
            op = op_of(fields)
            if op == OP_CHUNK:
                indexes: dict[int, np.ndarray] = {}
                while record is not None and op_of(record[0]) == OP_INDEX:
                    indexes[read_u32(record[0]["conn"])] = np.frombuffer(record[1], INDEX_ENTRY)
                    record = self._next_record()
                yield from self._chunk(fields, data, indexes)
            elif op == OP_CONNECTION:
                self._announce(ConnectionRecord(read_u32(fields["conn"]), fields["topic"].decode(), data))
                yield from self._flush()
            elif op == OP_MESSAGE and (connection := self.connections.get(read_u32(fields["conn"]))) is not None:
                t = time_ns(fields["time"])
                self._delivered += 1
                yield RawMessage(connection, t, t, data)

    def _next_record(self) -> tuple[dict[str, bytes], bytes] | None:
        """The next record of the data section, or None at its end (a cut-off tail is noted as damage)."""
        stream = self._file
        skipped = False  # a chunk too large to read was passed over: its own index data goes with it
        while True:
            start = stream.tell()
            if self._data_end and start >= self._data_end:
                return None
            try:
                fields, size = read_head(stream, self.path)
                if op_of(fields) == OP_INDEX:
                    size = self._index_size(fields, size, start)
                if size > self._size - stream.tell():
                    raise EOFError  # longer than what is left of the file
                if op_of(fields) == OP_CHUNK and size > stored_limit(self.max_chunk):
                    self.damage.note(
                        f"a chunk of {size} bytes at byte {start} is larger than --max-chunk-size "
                        f"{format_size(self.max_chunk)}",
                        "its messages could not be read (raise --max-chunk-size to read it)",
                        lost=True,
                    )
                    stream.seek(size, 1)
                    skipped = True
                    continue
                if skipped and op_of(fields) == OP_INDEX:
                    stream.seek(size, 1)
                    continue
                return fields, read_exactly(stream, size)
            except (EOFError, DamagedInputError) as err:
                later = [p for p in sorted(self._chunk_positions) if p > start]
                if later:  # the index knows where the next chunk starts: go on from there
                    reason = "is cut short" if isinstance(err, EOFError) else str(err).removeprefix(f"{self.path}: ")
                    self.damage.note(
                        f"the record at byte {start} {reason}",
                        f"the bytes up to the next chunk (byte {later[0]}) were skipped",
                        lost=True,
                    )
                    stream.seek(later[0])
                    skipped = False
                    continue
                self._note_end(start, err)
                return None

    def _note_end(self, start: int, err: BaseException) -> None:
        """The data section cannot be read from byte ``start`` on: a zero-filled tail, or a bag cut off there."""
        end = self._size
        if isinstance(err, ZeroRecord) and start + zeros_from(self._file, start) == end:
            self.damage.note(
                f"the bag ends in {end - start} zero bytes from byte {start} (never written: did the recorder "
                "lose power?)",
                "every record before them was read",
                lost=True,
            )
        elif start < end:
            self.damage.note(
                f"the bag is cut off or damaged at byte {start}",
                f"everything before it was read, its last {end - start} bytes could not be",
                lost=True,
            )

    def _index_size(self, fields: dict[str, bytes], size: int, start: int) -> int:
        """Index data length by its entry count; a record whose length field disagrees is read by its count."""
        if read_u32(fields.get("ver", u32(1))) != 1:
            raise DamagedInputError(f"{self.path}: index data version {read_u32(fields['ver'])} is not supported")
        expected = read_u32(fields["count"]) * INDEX_ENTRY.itemsize
        if expected > self._size - self._file.tell():
            raise DamagedInputError(
                f"{self.path}: the index data record at byte {start} states {expected // INDEX_ENTRY.itemsize} "
                "entries, more than the file holds"
            )
        if size != expected:
            # A known defect (scan_tools' demo.bag of 2010, for one): the data length disagrees with the entry
            # count. The count is right, so read that many entries and go on after them.
            self.damage.note(
                f"the index data record at byte {start} states {size} bytes for {expected // INDEX_ENTRY.itemsize} "
                f"entries ({expected} bytes)",
                "read by its entry count (nothing lost; `rosbag reindex` rewrites the index)",
                lost=False,
            )
        return expected

    def _chunk(self, fields: dict[str, bytes], data: bytes, indexes: dict[int, np.ndarray]) -> Iterator[Record]:
        chunk = Bag1Chunk(fields, data, indexes, self.connections, self.path, max_chunk=self.max_chunk)
        if not indexes or not chunk.channel_ids <= self.connections.keys():
            try:
                found, records = _index_content(chunk.content())
            except DamagedInputError as err:  # does not decompress: the chunks after it still can
                self.damage.note(str(err), "its messages could not be read", lost=True)
                return
            except _FIELD_ERRORS as err:
                self.damage.note(
                    f"a chunk's records are damaged ({_describe(err)})", "its messages could not be read", lost=True
                )
                return
            for record in records:
                self._announce(record)
            chunk.indexes = indexes or found
            yield from self._flush()
        self._delivered += chunk.message_count
        yield chunk

    def chunk_at(self, position: int) -> Bag1Chunk | None:
        """The chunk (with its index data) at ``position`` of the file, as the index gives it; None if it is
        not a readable chunk there."""
        self._file.seek(position)
        record = self._next_record()
        if record is None or op_of(record[0]) != OP_CHUNK:
            return None
        indexes: dict[int, np.ndarray] = {}
        while (following := self._next_record()) is not None and op_of(following[0]) == OP_INDEX:
            indexes[read_u32(following[0]["conn"])] = np.frombuffer(following[1], INDEX_ENTRY)
        return Bag1Chunk(record[0], record[1], indexes, self.connections, self.path)

    def close(self) -> None:
        self._file.close()


@dataclass(frozen=True)
class ChunkInfo:
    """A chunk as the bag's index describes it: where it starts, its time span, messages per connection."""

    position: int
    start_ns: int
    end_ns: int
    counts: dict[int, int]


class _Parts:
    """The content of a chunk being filled: its pieces, joined once when the chunk is finished."""

    def __init__(self) -> None:
        self.parts: list[bytes | np.ndarray] = []
        self.size = 0

    def __iadd__(self, part: bytes | np.ndarray) -> _Parts:
        self.parts.append(part)
        self.size += part.nbytes if isinstance(part, np.ndarray) else len(part)
        return self

    def __len__(self) -> int:
        return self.size

    def join(self) -> bytes:
        return b"".join(self.parts)


_MESSAGE_HEADER_SIZE = 8 + 13 + 17  # the fields op (1 byte), conn (4) and time (8), each with its length


@functools.lru_cache(maxsize=64)
def _message_record(size: int) -> np.dtype:
    """A message data record with a payload of ``size`` bytes, as ``build_record`` lays it out."""
    return np.dtype(
        [
            ("header_size", "<u4"),
            ("op", "S8"),
            ("conn_field", "S9"),
            ("conn", "<u4"),
            ("time_field", "S9"),
            ("sec", "<u4"),
            ("nsec", "<u4"),
            ("data_size", "<u4"),
            ("data", "u1", (size,)),
        ]
    )


class Rosbag1Writer:
    """Writes a ROS1 bag: copied input chunks, chunks of new messages (compressed like the input), index."""

    kept_metadata = frozenset({"callerid", "latching", "md5sum"})  # connection metadata a connection header keeps

    def __init__(self, path: Path, source: SourceInfo, compression: str | None = None) -> None:
        self._file = path.open("wb")
        # --compression: every chunk, copied ones recompressed where they differ (their content unchanged);
        # else new chunks like the input's (lz4 for another family's messages) and copied ones as they are.
        self._recompress = compression is not None
        if compression is None:
            compression = (source.compression or "none") if source.family == ROSBAG1 else "lz4"
        self._compression = compression
        self._compress = COMPRESSORS[self._compression]
        self._mirror = source.family == ROSBAG1
        # lz4: filtered scans go into the chunks of their originals (see bag1_pairing)
        self._pairing = Pairing(set()) if self._mirror and compression == "lz4" else None
        self._connections: dict[int, ConnectionRecord] = {}
        taken = source.channel_ids
        self._next_id = (max(taken) + 1 if taken else 1 << 30) if self._mirror else 0
        self._chunk_infos: list[tuple[int, int, int, dict[int, int]]] = []
        self.lost: list[tuple[str, int]] = []  # copied chunks found damaged (left out) on the worker, and their sizes
        self._in_chunks: set[int] = set()  # connections whose record went into some chunk already
        self._new_chunk()
        self._worker = WriteWorker("bag-writer")
        self._file.write(MAGIC + self._bag_header(0, 0, 0))

    @staticmethod
    def _bag_header(index_pos: int, conn_count: int, chunk_count: int) -> bytes:
        header = build_header(
            {
                "op": bytes([OP_BAG_HEADER]),
                "index_pos": u64(index_pos),
                "conn_count": u32(conn_count),
                "chunk_count": u32(chunk_count),
            }
        )
        padding = BAG_HEADER_SIZE - 8 - len(header)
        return u32(len(header)) + header + u32(padding) + b" " * padding

    def add_connection(self, like: Connection, topic: str) -> int:
        if like.encoding != "ros1":
            raise ScanbatchError(
                f"{like.topic} holds {like.encoding} messages; a ROS1 bag holds ros1 messages only"
                + (
                    " (converting between ROS 2 and ROS1 serialisation is not supported)"
                    if like.encoding == "cdr"
                    else ""
                )
            )
        native = like.native if isinstance(like.native, ConnectionRecord) else None
        if self._mirror and native is not None and topic == native.topic and native.conn not in self._connections:
            self._connections[native.conn] = native
            return native.conn
        if self._pairing is not None and native is not None:  # a filtered twin of an input connection
            self._pairing.sources.add(native.conn)
        while self._next_id in self._connections:
            self._next_id += 1
        conn = self._next_id
        self._next_id += 1
        if native is not None:
            fields = parse_header(native.header)
            fields["topic"] = topic.encode()
        else:
            fields = {
                "topic": topic.encode(),
                "type": _ros1_name(like.msgtype).encode(),
                "md5sum": (like.digest or _md5_of(like)).encode(),
                "message_definition": like.msgdef.encode(),
            }
            for name in ("callerid", "latching"):
                if name in like.metadata:
                    fields[name] = like.metadata[name].encode()
            if fields.get("latching", b"").lower() in (b"true", b"false"):  # MCAP's ros1 profile spells it so
                fields["latching"] = b"1" if fields["latching"].lower() == b"true" else b"0"
        self._connections[conn] = ConnectionRecord(conn, topic, build_header(fields))
        return conn

    def _new_chunk(self) -> None:
        self._buffer = _Parts()
        self._entries: dict[int, list[tuple[int, int]]] = {}
        self._start, self._end = None, 0

    def write(self, handle: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        if handle not in self._in_chunks:
            self._in_chunks.add(handle)
            self._buffer += self._connection_record(self._connections[handle])
        self._entries.setdefault(handle, []).append((log_time, len(self._buffer)))
        self._buffer += build_record(
            {"op": bytes([OP_MESSAGE]), "conn": u32(handle), "time": time_bytes(log_time)}, data
        )
        self._start = log_time if self._start is None else min(self._start, log_time)
        self._end = max(self._end, log_time)
        if len(self._buffer) >= CHUNK_THRESHOLD:
            self._finish_chunk()

    def write_block(self, handle: int, like: list[RawMessage], payloads: np.ndarray) -> None:
        """One message data record per payload row, packed at once (the layout ``write`` builds); with
        pairing, those whose originals wait in a held chunk go there."""
        if self._pairing is not None and self._pairing.holding:
            records = self._records(handle, like, payloads)
            rows = records.view(np.uint8).reshape(len(records), records.itemsize)
            new = handle not in self._in_chunks
            introduce = self._connection_record(self._connections[handle]) if new else b""
            rest = self._pairing.place(like, handle, rows, introduce)
            if not rest:  # else the new chunk below gets the connection record too (readers take either)
                self._in_chunks.add(handle)
            self._release()
            if not rest:
                return
            like, payloads = [like[i] for i in rest], payloads[rest]
        if handle not in self._in_chunks:
            self._in_chunks.add(handle)
            self._buffer += self._connection_record(self._connections[handle])
        count = len(payloads)
        records = self._records(handle, like, payloads)
        times = np.array([m.log_time for m in like], np.int64)
        first = len(self._buffer)
        offsets = range(first, first + count * records.itemsize, records.itemsize)
        self._entries.setdefault(handle, []).extend(zip(times.tolist(), offsets, strict=True))
        self._buffer += records
        low, high = int(times.min()), int(times.max())
        self._start = low if self._start is None else min(self._start, low)
        self._end = max(self._end, high)
        if len(self._buffer) >= CHUNK_THRESHOLD:
            self._finish_chunk()

    @staticmethod
    def _records(handle: int, like: list[RawMessage], payloads: np.ndarray) -> np.ndarray:
        """The message data records of ``payloads`` on connection ``handle`` at the times of ``like``."""
        count, size = payloads.shape
        records = np.empty(count, _message_record(size))
        records["header_size"] = _MESSAGE_HEADER_SIZE
        records["op"] = b"\x04\x00\x00\x00op=\x02"
        records["conn_field"] = b"\x09\x00\x00\x00conn="
        records["conn"] = handle
        records["time_field"] = b"\x0d\x00\x00\x00time="
        times = np.array([m.log_time for m in like], np.int64)
        records["sec"], records["nsec"] = np.divmod(times, 1_000_000_000)
        records["data_size"] = size
        records["data"] = payloads
        return records

    def _release(self, force: bool = False) -> None:
        """Pairing: write the held chunks that are ready (all of them with ``force``), in file order."""
        for held in self._pairing.ready(force):
            self._worker.submit(lambda held=held: self._write_held(held), held.size)

    def _write_held(self, held: HeldChunk) -> None:
        """Worker thread: a held chunk with its filtered scans beside their originals, compressed anew."""
        content, indexes = merged(held)
        data = self._compress(content)
        fields = {"op": bytes([OP_CHUNK]), "compression": self._compression.encode(), "size": u32(len(content))}
        times = [e["sec"].astype(np.int64) * 10**9 + e["nsec"] for e in indexes.values() if len(e)]
        start, end = (int(min(t.min() for t in times)), int(max(t.max() for t in times))) if times else (0, 0)
        self._write_chunk((record_prefix(fields, len(data)), data), indexes, start, end)

    @staticmethod
    def _connection_record(record: ConnectionRecord) -> bytes:
        fields = {"op": bytes([OP_CONNECTION]), "conn": u32(record.conn), "topic": record.topic.encode()}
        return build_record(fields, record.header)

    def _finish_chunk(self) -> None:
        if not self._entries:
            return
        content, entries, start, end = self._buffer.join(), self._entries, self._start, self._end
        self._new_chunk()
        indexes = {}
        for conn, items in entries.items():
            times, offsets = np.array(items, dtype=np.int64).T
            indexes[conn] = np.rec.fromarrays([times // 10**9, times % 10**9, offsets], dtype=INDEX_ENTRY)

        def job() -> None:
            data = self._compress(content) if self._compress else content
            fields = {"op": bytes([OP_CHUNK]), "compression": self._compression.encode(), "size": u32(len(content))}
            self._write_chunk((record_prefix(fields, len(data)), data), indexes, start, end)

        self._worker.submit(job, 2 * len(content))

    def copy_chunk(self, chunk) -> bool:
        if not (self._mirror and isinstance(chunk, Bag1Chunk) and chunk.channel_ids <= self._connections.keys()):
            return False
        self._in_chunks.update(chunk.channel_ids)
        if self._pairing is not None and self._pairing.wants(chunk):
            self._pairing.hold_chunk(chunk)
            self._release()
            return True
        chunk.release()  # its content, if it was read, is not needed to copy it
        self._worker.submit(lambda: self._copy(chunk), chunk.size)
        return True

    def _copy(self, chunk: Bag1Chunk) -> None:
        """Worker thread: check that a copied chunk decompresses (it may not have been read), then write it as
        it is, or leave a damaged one out so that ROS1's rosbag still opens the output."""
        try:
            if chunk.compression != "none":
                chunk.validate()
            record = chunk.record_parts(self._compression if self._recompress else None)
        except DamagedInputError as err:
            self.lost.append(
                (f"{err}: its {chunk.message_count} messages were left out of the output", chunk.message_count)
            )
            return
        entries = [e for e in chunk.indexes.values() if len(e)]
        times = np.concatenate([e["sec"].astype(np.int64) * 10**9 + e["nsec"] for e in entries]) if entries else []
        start, end = (int(min(times)), int(max(times))) if len(times) else (0, 0)
        self._write_chunk(record, chunk.indexes, start, end)

    def _write_chunk(self, record: tuple[bytes, bytes], indexes: dict[int, np.ndarray], start: int, end: int) -> None:
        """Worker thread: a chunk record (its prefix, then its data: never joined) and its index data records."""
        position = self._file.tell()
        prefix, data = record
        self._file.write(prefix)
        self._file.write(data)
        parts = []
        for conn, entries in indexes.items():
            fields = {"op": bytes([OP_INDEX]), "ver": u32(1), "conn": u32(conn), "count": u32(len(entries))}
            parts.append(build_record(fields, np.ascontiguousarray(entries, dtype=INDEX_ENTRY).tobytes()))
        self._file.write(b"".join(parts))
        self._chunk_infos.append((position, start, end, {conn: len(e) for conn, e in indexes.items()}))

    def copy_extra(self, extra: Extra) -> str | None:
        return f"a ROS1 bag has no {extra.kind} records"

    def close(self) -> None:
        if self._pairing is not None:
            self._release(force=True)
        self._finish_chunk()
        self._worker.finish()
        index_pos = self._file.tell()
        parts = [self._connection_record(record) for record in self._connections.values()]
        for position, start, end, counts in self._chunk_infos:
            fields = {
                "op": bytes([OP_CHUNK_INFO]),
                "ver": u32(1),
                "chunk_pos": u64(position),
                "start_time": time_bytes(start),
                "end_time": time_bytes(end),
                "count": u32(len(counts)),
            }
            parts.append(build_record(fields, b"".join(u32(c) + u32(n) for c, n in counts.items())))
        self._file.write(b"".join(parts))
        self._file.seek(len(MAGIC))
        self._file.write(self._bag_header(index_pos, len(self._connections), len(self._chunk_infos)))
        self._file.close()

    def abort(self) -> None:
        if self._pairing is not None:
            self._pairing.clear()
        self._worker.cancel()
        with contextlib.suppress(Exception):
            self._file.close()


def _ros1_name(msgtype: str) -> str:
    package, _, name = msgtype.rpartition("/")
    return f"{package.removesuffix('/msg')}/{name}"


def _md5_of(like: Connection) -> str:
    """An MCAP ros1 channel carries no md5sum unless its metadata has one: compute it from the schema."""
    if md5 := like.metadata.get("md5sum"):
        return md5
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore

    package, _, name = _ros1_name(like.msgtype).rpartition("/")
    typename = f"{package}/msg/{name}"
    store = Typestore()
    try:
        store.register(get_types_from_msg(like.msgdef, typename))
        return store.generate_msgdef(typename)[1]
    except Exception as err:
        raise ScanbatchError(f"{like.topic}: cannot compute the ROS1 md5sum of {like.msgtype}: {err}") from None
