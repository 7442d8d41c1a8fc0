"""ROS1 bag v2.0 files (uncompressed, bz2 or lz4 chunks): read record by record, chunks copied whole.

The reader walks the file in order instead of through its index, so it also reads bags that are not
indexed (a ``.bag.active`` left behind) or whose index is damaged, and it yields each chunk with its
index data so the writer can copy it byte for byte; only chunks holding scans are decompressed.
rosbags.rosbag1 cannot do either (it needs the index and re-serialises every message); it remains
the independent reader in the tests.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from scanbatch.errors import DamagedInputError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, stored_limit
from scanbatch.io.magic import BAG1_MAGIC
from scanbatch.io.records import (
    ROSBAG1,
    Connection,
    DamageLog,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    Summary,
    check_promised,
    zeros_from,
)
from scanbatch.io.rosbag1.chunk import FIELD_ERRORS, Bag1Chunk, ChunkInfo, ConnectionRecord, describe
from scanbatch.io.rosbag1.format import (
    INDEX_ENTRY,
    OP_BAG_HEADER,
    OP_CHUNK,
    OP_CHUNK_INFO,
    OP_CONNECTION,
    OP_INDEX,
    OP_MESSAGE,
    ZeroRecord,
    op_of,
    parse_header,
    read_exactly,
    read_head,
    read_u32,
    records_in,
    time_ns,
    u32,
)
from scanbatch.io.rosbag1.summary import summary_of


def _connection(record: ConnectionRecord) -> Connection:
    fields = parse_header(record.header)
    text = {name: value.decode("utf-8", "replace") for name, value in fields.items()}
    metadata: dict[str, str] = {name: text[name] for name in ("callerid", "latching") if name in text}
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


class Rosbag1Reader(Reader):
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
        except FIELD_ERRORS as err:
            self._file.close()
            raise UnreadableInputError(f"{self.path}: the bag header or index is damaged ({describe(err)})") from None
        except BaseException:
            self._file.close()
            raise

    def _open(self) -> None:
        if self._file.read(len(BAG1_MAGIC)) != BAG1_MAGIC:  # nothing of it can be read: not a recording (exit 3)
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
        self.info = SourceInfo(family=ROSBAG1, path=self.path, profile="ros1")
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
        except FIELD_ERRORS as err:
            where = self._file.tell()
            self.damage.note(
                f"a damaged record near byte {where} ({describe(err)})",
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
            except FIELD_ERRORS as err:
                self.damage.note(
                    f"a chunk's records are damaged ({describe(err)})", "its messages could not be read", lost=True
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
        return Bag1Chunk(record[0], record[1], indexes, self.connections, self.path, max_chunk=self.max_chunk)

    def summary(self) -> Summary | None:
        """Counts and times from the bag's index (reading only the index data of the chunks that hold each
        connection's first and last messages); None for a bag without a readable index."""
        if not self.info.connections_first:
            return None
        return summary_of(self.connections, self.chunk_infos, self.chunk_at)

    def close(self) -> None:
        self._file.close()
