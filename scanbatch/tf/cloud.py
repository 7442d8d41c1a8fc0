"""Filtered scans as sensor_msgs/PointCloud2 in a target frame, as laser_filters' scan_to_cloud_filter_chain.

The cloud is laser_geometry's high-fidelity projection with its default channels: fields x, y, z
(float32), intensity (float32, only when the scan has intensities) and index (int32, the beam), one
point per projected beam (range_min <= r < range_max), height 1, little-endian, is_dense false.
Payloads are written by hand for ros1 and little-endian CDR.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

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
        id=-1,  # not an input connection: writers create it as a new topic
        topic=topic,
        msgtype="sensor_msgs/PointCloud2" if ros1 else POINTCLOUD2,
        encoding="ros1" if ros1 else "cdr",
        msgdef=msgdef,
        schema_encoding="ros1msg" if ros1 else "ros2msg",
        digest=digest,
        metadata={k: v for k, v in like.metadata.items() if k in keep},
    )


# ROS 2's sensor_msgs/PointCloud2 and what it uses: registering these four is much quicker than loading a
# whole rosbags type store, and gives the same definition text and RIHS01 hash (tests check it).
_ROS2_TYPES = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "sensor_msgs/msg/PointField": "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n"
    "uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count",
    POINTCLOUD2: "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n"
    "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense",
}


@lru_cache(maxsize=2)
def _definition(ros1: bool) -> tuple[str, str]:
    """PointCloud2's message definition and its md5sum (ROS1) or RIHS01 type hash (ROS 2), from rosbags."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if ros1:
        return get_typestore(Stores.ROS1_NOETIC).generate_msgdef(POINTCLOUD2, ros_version=1)
    store = get_typestore(Stores.EMPTY)
    for name, text in _ROS2_TYPES.items():
        store.register(get_types_from_msg(text, name))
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
    table["x"], table["y"], table["z"] = points.x, points.y, points.heights()
    table["index"] = np.arange(beams, dtype=np.int32)
    if k > 0:
        # laser_geometry reads intensities[i] for every projected beam (past the end when there are fewer)
        intensity = np.full((n, beams), np.nan, np.float32)
        intensity[:, : min(k, beams)] = batch.intensities[:, :beams]
        table["intensity"] = intensity
    keep = points.valid & points.ok[:, None]
    data = table[keep].tobytes()  # every cloud's points, one after the other
    ends = np.cumsum(keep.sum(axis=1)) * dtype.itemsize
    head = _Header(frame, dtype, encoding)
    out: list[bytes | None] = []
    start = 0
    for i, end in enumerate(ends.tolist()):
        if not points.ok[i]:
            out.append(None)
            continue
        out.append(head.pack(int(batch.seq[i]), int(batch.stamp_sec[i]), int(batch.stamp_nsec[i]), data[start:end]))
        start = end
    return out


class _Header:
    """Everything of a PointCloud2 payload around its data, with the frame and fields written once."""

    def __init__(self, frame: str, dtype: np.dtype, encoding: str) -> None:
        self.ros1 = encoding == "ros1"
        self.step = dtype.itemsize
        name = frame.encode()
        layout: Mapping[str, tuple[Any, ...]] = dtype.fields or {}  # point_dtype's: a structured dtype
        fields = [(f, layout[f][1], _INT32 if f == "index" else _FLOAT32) for f in dtype.names or ()]
        if self.ros1:
            self.frame = struct.pack("<I", len(name)) + name
            self.fields = struct.pack("<I", len(fields)) + b"".join(
                struct.pack("<I", len(f)) + f.encode() + struct.pack("<IBI", offset, datatype, 1)
                for f, offset, datatype in fields
            )
            return
        # CDR: 4-byte alignment counted from the end of the encapsulation; the frame string starts at 8
        frame_block = struct.pack("<I", len(name) + 1) + name + b"\x00"
        self.frame = frame_block + b"\x00" * (-(8 + len(frame_block)) % 4)
        block = bytearray(struct.pack("<I", len(fields)))
        for f, offset, datatype in fields:
            block += struct.pack("<I", len(f) + 1) + f.encode() + b"\x00"
            block += b"\x00" * (-len(block) % 4)
            block += struct.pack("<IB", offset, datatype) + b"\x00\x00\x00" + struct.pack("<I", 1)
        self.fields = bytes(block)  # starts 4-aligned, and holds nothing wider than 4 bytes

    def pack(self, seq: int, sec: int, nsec: int, data: bytes) -> bytes:
        width = len(data) // self.step
        if self.ros1:
            return b"".join(
                (
                    struct.pack("<III", seq, sec, nsec),
                    self.frame,
                    struct.pack("<II", 1, width),
                    self.fields,
                    struct.pack("<BIII", 0, self.step, self.step * width, len(data)),
                    data,
                    b"\x00",
                )
            )
        return b"".join(
            (
                b"\x00\x01\x00\x00",
                struct.pack("<iI", sec, nsec),
                self.frame,
                struct.pack("<II", 1, width),
                self.fields,
                b"\x00\x00\x00\x00",  # is_bigendian, then padding to point_step
                struct.pack("<III", self.step, self.step * width, len(data)),
                data,
                b"\x00",
            )
        )
