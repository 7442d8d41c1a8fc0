"""Reading every scan of an MCAP file, three ways, each timed in its own process once its imports are done:

  python bench/readers.py scanbatch FILE     scanbatch's API: Recording.batches(), numpy batches of every scan
  python bench/readers.py rosbags FILE       rosbags' AnyReader, each scan deserialised to a message object
  python bench/readers.py decompress FILE    only decompressing the file's chunks: the floor for any reader

Prints one JSON line: the seconds the reading took and the scans (or bytes) it went through.
"""

from __future__ import annotations

import json
import struct
import sys
import time
from pathlib import Path

LASERSCAN = ("sensor_msgs/msg/LaserScan", "sensor_msgs/LaserScan")


def read_scanbatch(path: Path) -> dict[str, float]:
    import scanbatch
    import scanbatch.io.mcap  # imports done before the clock starts, as for the others

    scanbatch.open  # noqa: B018
    started = time.perf_counter()
    scans = beams = 0
    with scanbatch.open(path) as rec:
        for _, batch in rec.batches(batch_size=1024):
            scans += len(batch)
            beams += batch.ranges.size
    return {"seconds": time.perf_counter() - started, "scans": scans, "beams": beams}


def read_rosbags(path: Path) -> dict[str, float]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    started = time.perf_counter()
    scans = beams = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        connections = [c for c in reader.connections if c.msgtype in LASERSCAN]
        for connection, _, data in reader.messages(connections=connections):
            message = reader.deserialize(data, connection.msgtype)
            scans += 1
            beams += len(message.ranges)
    return {"seconds": time.perf_counter() - started, "scans": scans, "beams": beams}


_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start time, end time, uncompressed size, crc


def read_decompress(path: Path) -> dict[str, float]:
    """Every chunk record read and decompressed (found through the summary's chunk index), nothing more."""
    import zstandard
    from mcap.reader import make_reader

    started = time.perf_counter()
    decompressor = zstandard.ZstdDecompressor()
    total = 0
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset)
            record = stream.read(index.chunk_length)
            size = _CHUNK_HEAD.unpack_from(record)[4]
            (name_length,) = struct.unpack_from("<I", record, _CHUNK_HEAD.size)
            compression = record[_CHUNK_HEAD.size + 4 : _CHUNK_HEAD.size + 4 + name_length].decode()
            data = memoryview(record)[_CHUNK_HEAD.size + 4 + name_length + 8 :]
            if compression == "zstd":
                total += len(decompressor.decompress(data, max_output_size=size))
            elif compression == "lz4":
                import lz4.frame

                total += len(lz4.frame.decompress(data))
            else:
                total += len(data)
    return {"seconds": time.perf_counter() - started, "bytes": total}


READERS = {"scanbatch": read_scanbatch, "rosbags": read_rosbags, "decompress": read_decompress}

if __name__ == "__main__":
    print(json.dumps(READERS[sys.argv[1]](Path(sys.argv[2]))))
