"""Filtered scans as sensor_msgs/PointCloud2 in a target frame, as laser_filters' scan_to_cloud_filter_chain.

The cloud is laser_geometry's high-fidelity projection with its default channels: fields x, y, z
(float32), intensity (float32, only when the scan has intensities) and index (int32, the beam), one
point per projected beam (range_min <= r < range_max), height 1, little-endian, is_dense false.
Payloads are written by hand for ros1 and little-endian CDR.
"""

from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np

from scanbatch.io import Connection
from scanbatch.scan import ScanBatch
from scanbatch.tf.project import Projection

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
_FLOAT32, _INT32 = 7, 5  # sensor_msgs/PointField datatypes


def cloud_connection(like: Connection, topic: str) -> Connection:
    """A PointCloud2 connection in the encoding of the scan connection ``like`` (definition and hash included)."""
    ros1 = like.encoding == "ros1"
    msgdef, digest = _definition(ros1)
    keep = ("callerid",) if ros1 else ("offered_qos_profiles",)
    return Connection(
        id=-1,
        topic=topic,
        msgtype="sensor_msgs/PointCloud2" if ros1 else POINTCLOUD2,
        encoding="ros1" if ros1 else "cdr",
        msgdef=msgdef,
        schema_encoding="ros1msg" if ros1 else "ros2msg",
        digest=digest,
        metadata={k: v for k, v in like.metadata.items() if k in keep},
    )


@lru_cache(maxsize=2)
def _definition(ros1: bool) -> tuple[str, str]:
    from rosbags.typesys import Stores, get_typestore

    if ros1:
        return get_typestore(Stores.ROS1_NOETIC).generate_msgdef(POINTCLOUD2, ros_version=1)
    store = get_typestore(Stores.LATEST)
    return store.generate_msgdef(POINTCLOUD2, ros_version=2)[0], store.hash_rihs01(POINTCLOUD2)


def point_dtype(with_intensity: bool) -> np.dtype:
    names = ["x", "y", "z"] + (["intensity"] if with_intensity else []) + ["index"]
    formats = ["<f4"] * (len(names) - 1) + ["<i4"]
    return np.dtype({"names": names, "formats": formats})


def encode_clouds(batch: ScanBatch, points: Projection, frame: str, encoding: str) -> list[bytes | None]:
    """One PointCloud2 payload per scan of ``batch`` (None where its projection failed)."""
    n, beams = batch.ranges.shape
    k = batch.intensities.shape[1]
    dtype = point_dtype(k > 0)
    table = np.zeros((n, beams), dtype)
    table["x"], table["y"], table["z"] = points.x, points.y, points.z
    table["index"] = np.arange(beams, dtype=np.int32)
    if k > 0:
        # laser_geometry reads intensities[i] for every projected beam (past the end when there are fewer)
        intensity = np.full((n, beams), np.nan, np.float32)
        intensity[:, : min(k, beams)] = batch.intensities[:, :beams]
        table["intensity"] = intensity
    fields = [(name, dtype.fields[name][1], _INT32 if name == "index" else _FLOAT32) for name in dtype.names]
    out: list[bytes | None] = []
    for i in range(n):
        if not points.ok[i]:
            out.append(None)
            continue
        data = table[i][points.valid[i]].tobytes()
        stamp = (int(batch.stamp_sec[i]), int(batch.stamp_nsec[i]))
        head = (int(batch.seq[i]), stamp, frame, len(data) // dtype.itemsize, fields, dtype.itemsize)
        out.append(_ros1(*head, data) if encoding == "ros1" else _cdr(*head, data))
    return out


def _ros1(seq: int, stamp: tuple[int, int], frame: str, width: int, fields, step: int, data: bytes) -> bytes:
    name = frame.encode()
    parts = [struct.pack("<IIII", seq, stamp[0], stamp[1], len(name)), name, struct.pack("<III", 1, width, len(fields))]
    for field, offset, datatype in fields:
        encoded = field.encode()
        parts += [struct.pack("<I", len(encoded)), encoded, struct.pack("<IBI", offset, datatype, 1)]
    parts += [struct.pack("<BIII", 0, step, step * width, len(data)), data, b"\x00"]
    return b"".join(parts)


class _Cdr:
    """Little-endian CDR with alignment counted from after the encapsulation header."""

    def __init__(self) -> None:
        self.body = bytearray()

    def align(self, size: int) -> None:
        self.body += b"\x00" * (-len(self.body) % size)

    def put(self, fmt: str, *values: int) -> None:
        self.align(struct.calcsize(fmt[1]))
        self.body += struct.pack(fmt, *values)

    def string(self, text: str) -> None:
        encoded = text.encode()
        self.put("<I", len(encoded) + 1)
        self.body += encoded + b"\x00"


def _cdr(seq: int, stamp: tuple[int, int], frame: str, width: int, fields, step: int, data: bytes) -> bytes:
    out = _Cdr()
    out.put("<i", stamp[0])
    out.put("<I", stamp[1])
    out.string(frame)
    out.put("<I", 1)
    out.put("<I", width)
    out.put("<I", len(fields))
    for field, offset, datatype in fields:
        out.string(field)
        out.put("<I", offset)
        out.put("<B", datatype)
        out.put("<I", 1)
    out.put("<B", 0)
    out.put("<I", step)
    out.put("<I", step * width)
    out.put("<I", len(data))
    out.body += data
    out.put("<B", 0)
    return b"\x00\x01\x00\x00" + bytes(out.body)
