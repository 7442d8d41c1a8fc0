"""Writing ROS1 bag v2.0 files: input chunks copied byte for byte, new messages in chunks of their own (compressed
like the input), then the index (connection and chunk info records)."""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io.magic import BAG1_MAGIC
from scanbatch.io.records import ROSBAG1, Chunk, Connection, Extra, RawMessage, SourceInfo, Table, Writer
from scanbatch.io.rosbag1.chunk import Bag1Chunk, ConnectionRecord
from scanbatch.io.rosbag1.format import (
    BAG_HEADER_SIZE,
    COMPRESSORS,
    INDEX_ENTRY,
    OP_BAG_HEADER,
    OP_CHUNK,
    OP_CHUNK_INFO,
    OP_CONNECTION,
    OP_INDEX,
    OP_MESSAGE,
    build_header,
    build_record,
    parse_header,
    record_prefix,
    time_bytes,
    u32,
    u64,
)
from scanbatch.io.rosbag1.pairing import HeldChunk, Pairing, merged
from scanbatch.io.worker import WriteWorker

if TYPE_CHECKING:
    from typing_extensions import Buffer

CHUNK_THRESHOLD = 768 * 1024  # rosbag record's default chunk size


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
        return b"".join(cast("list[Buffer]", self.parts))  # arrays are buffers (numpy types it from Python 3.12)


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


class Rosbag1Writer(Writer):
    """Writes a ROS1 bag: copied input chunks, chunks of new messages (compressed like the input), index."""

    kept_metadata: frozenset[str] | None = frozenset({"callerid", "latching", "md5sum"})  # a connection header's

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
        # lz4: filtered scans go into the chunks of their originals (see rosbag1/pairing.py)
        self._pairing = Pairing(set()) if self._mirror and compression == "lz4" else None
        self._connections: dict[int, ConnectionRecord] = {}
        taken = source.channel_ids
        self._next_id = (max(taken) + 1 if taken else 1 << 30) if self._mirror else 0
        self._chunk_infos: list[tuple[int, int, int, dict[int, int]]] = []
        self.lost: list[tuple[str, int]] = []  # copied chunks found damaged (left out) on the worker, and their sizes
        self._in_chunks: set[int] = set()  # connections whose record went into some chunk already
        self._new_chunk()
        self._worker = WriteWorker("bag-writer")
        self._file.write(BAG1_MAGIC + self._bag_header(0, 0, 0))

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
                + (" (give no --encoding, or convert them: scanbatch converts cdr)" if like.encoding == "cdr" else "")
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
        self._start: int | None = None
        self._end = 0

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
        assert self._pairing is not None
        for held in self._pairing.ready(force):
            self._worker.submit(functools.partial(self._write_held, held), held.size)

    def _compressed(self, content: bytes) -> bytes:
        return self._compress(content) if self._compress is not None else content

    def _write_held(self, held: HeldChunk) -> None:
        """Worker thread: a held chunk with its filtered scans beside their originals, compressed anew."""
        content, indexes = merged(held)
        data = self._compressed(content)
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
        content, entries, end = self._buffer.join(), self._entries, self._end
        start = self._start if self._start is not None else 0
        self._new_chunk()
        indexes: dict[int, np.ndarray] = {}
        for conn, items in entries.items():
            times, offsets = np.array(items, dtype=np.int64).T
            indexes[conn] = np.rec.fromarrays([times // 10**9, times % 10**9, offsets], dtype=INDEX_ENTRY)

        def job() -> None:
            data = self._compressed(content)
            fields = {"op": bytes([OP_CHUNK]), "compression": self._compression.encode(), "size": u32(len(content))}
            self._write_chunk((record_prefix(fields, len(data)), data), indexes, start, end)

        self._worker.submit(job, 2 * len(content))

    def copy_chunk(self, chunk: Chunk) -> bool:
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
        times = np.concatenate([e["sec"].astype(np.int64) * 10**9 + e["nsec"] for e in entries]) if entries else None
        start, end = (int(times.min()), int(times.max())) if times is not None else (0, 0)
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

    def copy_table(self, table: Table) -> bool:
        return False  # a ROS1 bag holds chunks only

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
        self._file.seek(len(BAG1_MAGIC))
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
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    package, _, name = _ros1_name(like.msgtype).rpartition("/")
    typename = f"{package}/msg/{name}"
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(like.msgdef, typename))
        return store.generate_msgdef(typename)[1]
    except Exception as err:
        raise ScanbatchError(f"{like.topic}: cannot compute the ROS1 md5sum of {like.msgtype}: {err}") from None
