"""Hostile inputs built from a few records: compression bombs, lying length fields, odd definitions.

Each builder writes the records by hand (mcap's record classes for MCAP, the bag v2.0 layout for ROS1)
so that a test can state exactly what is wrong with the file; nothing here uses scanbatch's own I/O.
The bombs are tiny: a zstd frame of RLE blocks, bz2 streams of zeros, repeated independent lz4 blocks.
"""

from __future__ import annotations

import bz2
import os
import resource
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import zlib
from pathlib import Path

import lz4.frame
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, MessageIndex, Schema
from recordings import ROS1_STORE, ROS2_STORE, SCAN, Scan, serialize_scan

MCAP_MAGIC = b"\x89MCAP0\r\n"
MiB = 1 << 20
GiB = 1 << 30


# -- compression bombs ------------------------------------------------------------------------------


def zstd_zeros(size: int, prefix: bytes = b"") -> bytes:
    """A zstd frame of ``prefix`` (at most 128 KiB, stored raw) and then ``size`` zero bytes (rounded up to 128
    KiB) made of RLE blocks: 4 bytes per 128 KiB, with no content size in its header, so only decompressing
    it tells how large it is."""
    block = 128 * 1024
    count = max(1, -(-size // block))
    frame = bytearray(b"\x28\xb5\x2f\xfd\x00\x38")  # magic; no content size; window 128 KiB
    if prefix:
        frame += (len(prefix) << 3).to_bytes(3, "little") + prefix  # a raw block
    for k in range(count):
        frame += ((block << 3) | (1 << 1) | (k == count - 1)).to_bytes(3, "little") + b"\x00"
    return bytes(frame)


def bz2_zeros(size: int) -> bytes:
    """Concatenated bz2 streams of zeros (as ``bz2.decompress`` and ROS1's rosbag read them): ~80 bytes per
    45 MiB."""
    piece = 45 * MiB
    one = bz2.compress(b"\0" * piece)
    return one * max(1, -(-size // piece))


def lz4_zeros(size: int) -> bytes:
    """An lz4 frame of ``size`` zero bytes (rounded up to 4 MiB): one independent 4 MiB block, repeated; no
    content size, no checksum."""
    block = 4 * MiB
    frame = lz4.frame.compress(
        b"\0" * block, block_size=lz4.frame.BLOCKSIZE_MAX4MB, block_linked=False, store_size=False
    )
    header, body = frame[:7], frame[7:-4]  # magic + FLG + BD + HC; one block; the end mark
    return header + body * max(1, -(-size // block)) + b"\0\0\0\0"


# -- MCAP --------------------------------------------------------------------------------------------


def records_bytes(*records) -> bytes:
    """MCAP records, serialised one after the other."""
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def scan_payload(encoding: str = "cdr", beams: int = 30, **fields) -> bytes:
    return serialize_scan(Scan(ranges=[1.0] * beams, intensities=[5.0] * beams, **fields), encoding)


def scan_schema(encoding: str = "cdr", definition: str | None = None) -> Schema:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    version = 1 if encoding == "ros1" else 2
    text = definition if definition is not None else store.generate_msgdef(SCAN, ros_version=version)[0]
    name = "sensor_msgs/LaserScan" if encoding == "ros1" else SCAN
    return Schema(id=1, name=name, encoding="ros1msg" if encoding == "ros1" else "ros2msg", data=text.encode())


def scan_channel(channel_id: int = 1, topic: str = "/scan", encoding: str = "cdr") -> Channel:
    return Channel(id=channel_id, topic=topic, message_encoding=encoding, schema_id=1, metadata={})


def message(data: bytes, log_time: int = 10**9, channel_id: int = 1) -> Message:
    return Message(channel_id=channel_id, sequence=0, log_time=log_time, publish_time=log_time, data=data)


def chunk_of(records: list, compression: str = "zstd", start: int = 10**9, end: int = 10**9) -> tuple[Chunk, bytes]:
    """An honest chunk holding ``records`` (and the uncompressed content, for message index offsets)."""
    content = records_bytes(*records)
    data = {"zstd": lambda c: __import__("zstandard").ZstdCompressor().compress(c), "lz4": lz4.frame.compress}.get(
        compression, lambda c: c
    )(content)
    return _chunk(len(content), zlib.crc32(content), compression, data, start, end), content


def bomb_chunk(size: int, compression: str = "zstd", stated: int | None = None) -> Chunk:
    """A chunk that decompresses to ``size`` zeros and states ``stated`` (default: the true size), CRC 0."""
    data = {"zstd": zstd_zeros, "lz4": lz4_zeros}[compression](size)
    block = 128 * 1024 if compression == "zstd" else 4 * MiB
    true = -(-size // block) * block
    return _chunk(true if stated is None else stated, 0, compression, data)


def _chunk(size: int, crc: int, compression: str, data: bytes, start: int = 10**9, end: int = 10**9) -> Chunk:
    return Chunk(
        message_start_time=start,
        message_end_time=end,
        uncompressed_size=size,
        uncompressed_crc=crc,
        compression=compression,
        data=data,
    )


def message_indexes(chunk_records: list) -> list[MessageIndex]:
    """The message indexes of a chunk's records (offsets into its content)."""
    indexes: dict[int, MessageIndex] = {}
    offset = 0
    for record in chunk_records:
        if isinstance(record, Message):
            indexes.setdefault(record.channel_id, MessageIndex(record.channel_id, [])).records.append(
                (record.log_time, offset)
            )
        offset += len(records_bytes(record))
    return list(indexes.values())


def mcap_bytes(*records, footer: bool = True) -> bytes:
    """An MCAP file of these records, without summary (read as a stream)."""
    head = records_bytes(Header(profile="ros2", library="hostile"), *records)
    tail = records_bytes(DataEnd(0), Footer(0, 0, 0)) + MCAP_MAGIC if footer else b""
    return MCAP_MAGIC + head + tail


def scan_chunk_records(count: int = 3, encoding: str = "cdr", beams: int = 30, t0: int = 10**9) -> list:
    return [scan_schema(encoding), scan_channel(encoding=encoding)] + [
        message(scan_payload(encoding, beams), t0 + k) for k in range(count)
    ]


# -- ROS1 bags ---------------------------------------------------------------------------------------


def _header(fields: dict[str, bytes]) -> bytes:
    out = b""
    for name, value in fields.items():
        field = name.encode() + b"=" + value
        out += struct.pack("<I", len(field)) + field
    return out


def bag_record(fields: dict[str, bytes], data: bytes) -> bytes:
    header = _header(fields)
    return struct.pack("<I", len(header)) + header + struct.pack("<I", len(data)) + data


def bag_connection(conn: int, topic: str, msgtype: str = "sensor_msgs/LaserScan") -> bytes:
    store = ROS1_STORE
    name = msgtype.replace("/", "/msg/", 1)
    definition, md5 = store.generate_msgdef(name)
    header = _header({"topic": topic.encode(), "type": msgtype.encode(), "md5sum": md5.encode()})
    header += _header({"message_definition": definition.encode()})
    return bag_record({"op": b"\x07", "conn": struct.pack("<I", conn), "topic": topic.encode()}, header)


def bag_message(conn: int, data: bytes, t_ns: int = 10**9) -> bytes:
    time = struct.pack("<II", *divmod(t_ns, 10**9))
    return bag_record({"op": b"\x02", "conn": struct.pack("<I", conn), "time": time}, data)


def bag_chunk(content: bytes, compression: str = "none", data: bytes | None = None, size: int | None = None) -> bytes:
    """A chunk record; ``data`` replaces the compressed content (a bomb), ``size`` the stated size."""
    packed = {"none": lambda c: c, "bz2": bz2.compress, "lz4": lz4.frame.compress}[compression](content)
    data = packed if data is None else data
    fields = {"op": b"\x05", "compression": compression.encode(), "size": struct.pack("<I", size or len(content))}
    return bag_record(fields, data)


def bag_index(conn: int, entries: list[tuple[int, int]], count: int | None = None) -> bytes:
    """An index data record: (time ns, offset in the chunk's content) per message; ``count`` may lie."""
    data = b"".join(struct.pack("<III", *divmod(t, 10**9), offset) for t, offset in entries)
    fields = {"op": b"\x04", "ver": struct.pack("<I", 1), "conn": struct.pack("<I", conn)}
    fields["count"] = struct.pack("<I", len(entries) if count is None else count)
    return bag_record(fields, data)


def bag_bytes(*records: bytes, index: bytes = b"", conn_count: int = 0, chunk_count: int = 0) -> bytes:
    """A bag: magic, a padded bag header (index_pos 0 = not indexed, unless ``index`` is given), records."""
    body = b"".join(records)
    index_pos = 13 + 4096 + len(body) if index else 0
    fields = {
        "op": b"\x03",
        "index_pos": struct.pack("<Q", index_pos),
        "conn_count": struct.pack("<I", conn_count),
        "chunk_count": struct.pack("<I", chunk_count),
    }
    header = _header(fields)
    padding = 4096 - 8 - len(header)
    return (
        b"#ROSBAG V2.0\n"
        + struct.pack("<I", len(header))
        + header
        + struct.pack("<I", padding)
        + b" " * padding
        + (body + index)
    )


def bag_chunk_info(chunk_pos: int, counts: dict[int, int], t_ns: int = 10**9) -> bytes:
    time = struct.pack("<II", *divmod(t_ns, 10**9))
    fields = {
        "op": b"\x06",
        "ver": struct.pack("<I", 1),
        "chunk_pos": struct.pack("<Q", chunk_pos),
        "start_time": time,
        "end_time": time,
        "count": struct.pack("<I", len(counts)),
    }
    return bag_record(fields, b"".join(struct.pack("<II", c, n) for c, n in counts.items()))


# -- ROS 2 -------------------------------------------------------------------------------------------


def replace_payloads(bag: Path, topic: str, payload: bytes) -> None:
    """Overwrite every stored message of ``topic`` in a sqlite3 bag (e.g. with a zstd bomb)."""
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as conn:
        conn.execute(
            "UPDATE messages SET data = ? WHERE topic_id = (SELECT id FROM topics WHERE name = ?)", (payload, topic)
        )
    conn.close()


# -- running under a memory limit --------------------------------------------------------------------


def run_limited(args: list, limit_mb: int = 700, timeout: float = 120, stdin=None) -> tuple[int, str, int]:
    """Run ``python -m scanbatch ARGS`` with its address space limited to ``limit_mb`` (a regression fails
    instead of eating the shared machine); returns (exit code, stderr, peak RSS in MB)."""
    limit = limit_mb * MiB

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    with tempfile.TemporaryFile() as err:
        process = subprocess.Popen(
            [sys.executable, "-m", "scanbatch", *map(str, args)],
            stdin=stdin if stdin is not None else subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            preexec_fn=cap,
        )
        timer = threading.Timer(timeout, process.kill)
        timer.start()
        try:
            _, status, usage = os.wait4(process.pid, 0)
        finally:
            timer.cancel()
        process.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        return process.returncode, err.read().decode(errors="replace"), usage.ru_maxrss // 1024
