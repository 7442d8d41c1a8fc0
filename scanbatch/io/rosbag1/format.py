"""The ROS1 bag v2.0 record layout: headers of name=value fields, then data; times as sec/nsec pairs."""

from __future__ import annotations

import bz2
import struct
from collections.abc import Callable, Iterator
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import numpy as np

from scanbatch.errors import DamagedInputError

OP_MESSAGE, OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
BAG_HEADER_SIZE = 4096  # the bag header record is padded to this size, so it can be rewritten in place
INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<II")
MAX_RECORD = 1 << 31


class ZeroRecord(DamagedInputError):
    """Zeros where a record should start (a tail the file system zero-filled)."""


def parse_header(data: bytes | memoryview) -> dict[str, bytes]:
    """The fields of a record header."""
    fields = {}
    pos, end = 0, len(data)
    while pos < end:
        (size,) = _U32.unpack_from(data, pos)
        field = bytes(data[pos + 4 : pos + 4 + size])
        name, sep, value = field.partition(b"=")
        if not sep or pos + 4 + size > end:
            raise ValueError("malformed record header")
        fields[name.decode("latin-1")] = value
        pos += 4 + size
    return fields


def build_header(fields: dict[str, bytes]) -> bytes:
    parts = []
    for name, value in fields.items():
        field = name.encode() + b"=" + value
        parts.append(_U32.pack(len(field)) + field)
    return b"".join(parts)


def build_record(fields: dict[str, bytes], data: bytes) -> bytes:
    return record_prefix(fields, len(data)) + data


def record_prefix(fields: dict[str, bytes], data_size: int) -> bytes:
    """A record without its data: header length, header, data length (write the data after it)."""
    header = build_header(fields)
    return _U32.pack(len(header)) + header + _U32.pack(data_size)


def u32(value: int) -> bytes:
    return _U32.pack(value)


def u64(value: int) -> bytes:
    return struct.pack("<Q", value)


def time_bytes(ns: int) -> bytes:
    return _TIME.pack(*divmod(ns, 1_000_000_000))


def time_ns(raw: bytes) -> int:
    sec, nsec = _TIME.unpack(raw)
    return sec * 1_000_000_000 + nsec


def read_u32(raw: bytes) -> int:
    return _U32.unpack(raw)[0]


def read_head(stream: BinaryIO, path: str) -> tuple[dict[str, bytes], int]:
    """The header fields and data size of the record at the stream's position (left at its data)."""
    start = stream.tell()
    head = stream.read(4)
    if len(head) < 4:
        raise EOFError
    (header_size,) = _U32.unpack(head)
    if header_size == 0:  # every record has an op field
        raise ZeroRecord(f"{path}: zeros at byte {start}, where a record should start")
    if header_size > MAX_RECORD:
        raise DamagedInputError(f"{path}: record at byte {start} has an impossible header length")
    header = stream.read(header_size)
    size_bytes = stream.read(4)
    if len(header) < header_size or len(size_bytes) < 4:
        raise EOFError
    try:
        fields = parse_header(header)
    except (ValueError, struct.error):
        raise DamagedInputError(f"{path}: record at byte {start} has a malformed header") from None
    return fields, _U32.unpack(size_bytes)[0]


def read_exactly(stream: BinaryIO, size: int) -> bytes:
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return data


def op_of(fields: dict[str, bytes]) -> int:
    return fields.get("op", b"\0")[0]


def record_at(content: bytes, offset: int) -> tuple[dict[str, bytes], int, int]:
    """(fields, data start, data size) of the record at ``offset`` of decompressed chunk content."""
    (header_size,) = _U32.unpack_from(content, offset)
    if header_size == 0:  # every record has an op field: zeros where a record should start
        raise ValueError(f"zeros at byte {offset} of the chunk, where a record should start")
    fields = parse_header(memoryview(content)[offset + 4 : offset + 4 + header_size])
    (size,) = _U32.unpack_from(content, offset + 4 + header_size)
    data_start = offset + 8 + header_size
    if data_start + size > len(content):
        raise ValueError("record runs past the end of its chunk")
    return fields, data_start, size


Columns = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def message_records(content: bytes, offsets: np.ndarray) -> Columns | None:
    """(conn, log time ns, data start, data size) of the message data records at ``offsets``, all at once, when
    their headers share the first one's layout (op, conn and time in one order, as every writer of a bag
    does); None otherwise (then read them one by one with ``record_at``)."""
    size = 4 + 38 + 4  # header length, the 3 fields op=(1 byte) conn=(4) time=(8), data length
    if not len(offsets) or int(offsets.max()) + size > len(content):
        return None
    first = int(offsets[0])
    if _U32.unpack_from(content, first)[0] != 38:
        return None
    template = content[first : first + size]
    try:
        fields = parse_header(template[4:42])
    except (ValueError, struct.error):
        return None
    if sorted(fields) != ["conn", "op", "time"] or fields["op"] != b"\x02":
        return None
    conn_at, time_at = template.index(b"conn=") + 5, template.index(b"time=") + 5
    rows = np.frombuffer(content, np.uint8)[offsets[:, None] + np.arange(size)]  # (n, 46)
    fixed = np.ones(size, bool)
    fixed[conn_at : conn_at + 4] = fixed[time_at : time_at + 8] = fixed[42:] = False
    if not (rows[:, fixed] == np.frombuffer(template, np.uint8)[fixed]).all():
        return None
    conn = np.ascontiguousarray(rows[:, conn_at : conn_at + 4]).view("<u4")[:, 0]
    sec, nsec = np.ascontiguousarray(rows[:, time_at : time_at + 8]).view("<u4").T
    lengths = np.ascontiguousarray(rows[:, 42:]).view("<u4")[:, 0].astype(np.int64)
    starts = offsets.astype(np.int64) + size
    if int((starts + lengths).max()) > len(content):
        return None
    return conn, sec.astype(np.int64) * 1_000_000_000 + nsec, starts, lengths


def records_in(content: bytes) -> Iterator[tuple[dict[str, bytes], int, int, int]]:
    """(fields, data start, data size, record offset) of each record in decompressed chunk content."""
    pos = 0
    while pos < len(content):
        fields, data_start, size = record_at(content, pos)
        yield fields, data_start, size, pos
        pos = data_start + size


def ros_lz4_compress(data: bytes) -> bytes:
    """lz4 frames as ``rosbag record --lz4`` (roslz4) writes them: 1 MB independent blocks, a content
    checksum and no content size. ROS1's own readers refuse lz4's default frames (linked 64 KB blocks
    with a content size), which is what rosbags writes."""
    return lz4.frame.compress(  # type: ignore[no-any-return]
        data, block_size=lz4.frame.BLOCKSIZE_MAX1MB, block_linked=False, content_checksum=True, store_size=False
    )


def _bz2_compress(data: bytes) -> bytes:
    return bz2.compress(data, 9)


COMPRESSORS: dict[str, Callable[[bytes], bytes] | None] = {"none": None, "bz2": _bz2_compress, "lz4": ros_lz4_compress}
