"""Deterministic benchmark recordings: two lidars (720 and 1081 beams) at 40 Hz, /tf at 50 Hz, a few others.

Written as MCAP (cdr, zstd chunks), ROS1 bag (lz4 chunks) and ROS 2 bag (sqlite3), each by its own
library's writer; scans are serialised with scanbatch's codec (byte-identical to rosbags', as
tests/scan/test_codec.py proves) because rosbags' per-message serialiser would dominate generation time.
"""

from __future__ import annotations

import heapq
import math
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from scanbatch.codec import CDR_LE, ROS1, encode_scans
from scanbatch.io.rosbag1.format import ros_lz4_compress
from scanbatch.simulate import pose_at, simulate_scans

ROS1_STORE = get_typestore(Stores.ROS1_NOETIC)
ROS1_STORE.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
ROS2_STORE = get_typestore(Stores.ROS2_HUMBLE)
START = 1_700_000_000.0
LIDARS = (("/scan_front", 720, 2 * math.pi, "laser_front"), ("/scan_rear", 1081, math.radians(270), "laser_rear"))
BLOCK = 2000  # scans simulated at once (bounded memory for big recordings)


def _events(scans: int, encoding: str) -> Iterator[tuple[int, str, str, bytes]]:
    """(log time, topic, type, payload) in time order: both lidars, /tf, /odom-like /status strings."""
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    variant = ROS1 if encoding == "ros1" else CDR_LE
    seconds = scans / 40.0
    streams = [
        _scan_stream(topic, beams, fov, frame, scans, variant, k) for k, (topic, beams, fov, frame) in enumerate(LIDARS)
    ]
    streams.append(_tf_stream(seconds, store, encoding))
    streams.append(_status_stream(seconds, store, encoding))
    yield from heapq.merge(*streams)


def _scan_stream(topic, beams, fov, frame, scans, variant, seed) -> Iterator[tuple[int, str, str, bytes]]:
    for start in range(0, scans, BLOCK):
        n = min(BLOCK, scans - start)
        batch = simulate_scans(n, beams=beams, fov=fov, start=START + start / 40.0, frame_id=frame, seed=seed + start)
        stamps = batch.stamp_sec * 10**9 + batch.stamp_nsec
        for t, payload in zip(stamps.tolist(), encode_scans(batch, variant), strict=True):
            yield t, topic, "sensor_msgs/msg/LaserScan", payload


def _serialize(store, msg, msgtype: str, encoding: str) -> bytes:
    return bytes(store.serialize_ros1(msg, msgtype) if encoding == "ros1" else store.serialize_cdr(msg, msgtype))


def _tf_stream(seconds: float, store, encoding: str) -> Iterator[tuple[int, str, str, bytes]]:
    T = store.types
    times = START + np.arange(int(seconds * 50)) / 50.0
    x, y, yaw = pose_at(times - START)
    extra = {"seq": 0} if encoding == "ros1" else {}
    for k, t in enumerate(times.tolist()):
        sec = int(t)
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9)), frame_id="odom", **extra
        )
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=header,
            child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(x[k]), y=float(y[k]), z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(yaw[k] / 2), w=math.cos(yaw[k] / 2)
                ),
            ),
        )
        msg = T["tf2_msgs/msg/TFMessage"](transforms=[tf])
        yield (
            round(t * 1e9),
            "/tf",
            "tf2_msgs/msg/TFMessage",
            _serialize(store, msg, "tf2_msgs/msg/TFMessage", encoding),
        )


def _status_stream(seconds: float, store, encoding: str) -> Iterator[tuple[int, str, str, bytes]]:
    for k in range(int(seconds)):
        msg = store.types["std_msgs/msg/String"](data=f"battery {100 - k * 0.01:.2f} %")
        yield (
            int((START + k) * 1e9),
            "/status",
            "std_msgs/msg/String",
            _serialize(store, msg, "std_msgs/msg/String", encoding),
        )


def write_mcap(path: Path, scans: int) -> None:
    with path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="scanbatch bench")
        channels: dict[str, int] = {}
        for t, topic, msgtype, payload in _events(scans, "cdr"):
            if topic not in channels:
                msgdef = ROS2_STORE.generate_msgdef(msgtype, ros_version=2)[0]
                schema = writer.register_schema(msgtype, "ros2msg", msgdef.encode())
                channels[topic] = writer.register_channel(topic, "cdr", schema)
            writer.add_message(channels[topic], t, payload, t)
        writer.finish()


def write_rosbag1(path: Path, scans: int) -> None:
    writer = Bag1Writer(path)
    writer.set_compression(Bag1Writer.CompressionFormat.LZ4)
    writer.compressor = ros_lz4_compress  # as `rosbag record --lz4` writes it
    with writer:
        connections = {}
        for t, topic, msgtype, payload in _events(scans, "ros1"):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ROS1_STORE, callerid="/bench")
            writer.write(connections[topic], t, payload)


def write_rosbag2(path: Path, scans: int) -> None:
    with Bag2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connections = {}
        for t, topic, msgtype, payload in _events(scans, "cdr"):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ROS2_STORE)
            writer.write(connections[topic], t, payload)


WRITERS = {
    "mcap": (write_mcap, "bench.mcap"),
    "rosbag1": (write_rosbag1, "bench.bag"),
    "rosbag2": (write_rosbag2, "bench_ros2"),
}


def generate(directory: Path, scans: int, formats: list[str]) -> dict[str, Path]:
    """The recordings of ``scans`` scans per lidar in ``directory`` (reused when already there)."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for fmt in formats:
        write, name = WRITERS[fmt]
        path = directory / f"{scans}" / name
        marker = path.with_name(name + ".done")
        if not marker.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
            write(path, scans)
            marker.touch()
        paths[fmt] = path
    return paths


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="write the benchmark recordings")
    parser.add_argument("--scans", type=int, required=True)
    parser.add_argument("--formats", default="mcap,rosbag1,rosbag2")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    for fmt, path in generate(args.out, args.scans, args.formats.split(",")).items():
        print(f"{fmt}\t{path}")
