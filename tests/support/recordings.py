"""Real recordings for tests, written and read back with rosbags and mcap directly.

Nothing here uses scanbatch's own I/O or codec: scans are serialised by rosbags' typestores, files
written by the libraries' writers, outputs read back with rosbags (bags) or mcap + mcap-ros2-support
(MCAP), so a test compares scanbatch against independent code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Bag1Reader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import denormalize_msgtype

ROS1_STORE = get_typestore(Stores.ROS1_NOETIC)
ROS2_STORE = get_typestore(Stores.ROS2_HUMBLE)
if "tf2_msgs/msg/TFMessage" not in ROS1_STORE.types:  # the Noetic store lacks tf2_msgs
    ROS1_STORE.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
SCAN = "sensor_msgs/msg/LaserScan"

# Every combination the end-to-end issue names: (family, detail) -> how to write it.
FORMATS = [
    ("mcap", "cdr"),
    ("mcap", "ros1"),
    ("rosbag1", "none"),
    ("rosbag1", "bz2"),
    ("rosbag1", "lz4"),
    ("rosbag2", "sqlite3"),
    ("rosbag2", "mcap"),
]


@dataclass
class Scan:
    """A LaserScan as plain values (floats are float32 values)."""

    ranges: list[float]
    intensities: list[float] = field(default_factory=list)
    angle_min: float = -1.0
    angle_max: float = 1.0
    angle_increment: float = 0.01
    time_increment: float = 0.0
    scan_time: float = 0.1
    range_min: float = 0.05
    range_max: float = 10.0
    sec: int = 100
    nsec: int = 0
    frame_id: str = "laser"
    seq: int = 0


def scans_from_batch(batch) -> list[Scan]:
    """Scans of a scanbatch.simulate batch (a convenient source of realistic values)."""
    return [
        Scan(
            ranges=batch.ranges[i].tolist(),
            intensities=batch.intensities[i].tolist(),
            angle_min=float(batch.angle_min[i]),
            angle_max=float(batch.angle_max[i]),
            angle_increment=float(batch.angle_increment[i]),
            time_increment=float(batch.time_increment[i]),
            scan_time=float(batch.scan_time[i]),
            range_min=float(batch.range_min[i]),
            range_max=float(batch.range_max[i]),
            sec=int(batch.stamp_sec[i]),
            nsec=int(batch.stamp_nsec[i]),
            frame_id=str(batch.frame_id[i]),
            seq=int(batch.seq[i]),
        )
        for i in range(len(batch))
    ]


def scan_from_json(d: dict) -> Scan:
    """A parity-vector LaserScan (non-finite values are the strings nan/inf/-inf)."""
    h = d["header"]
    return Scan(
        ranges=[float(v) for v in d["ranges"]],
        intensities=[float(v) for v in d["intensities"]],
        **{
            k: float(d[k])
            for k in (
                "angle_min",
                "angle_max",
                "angle_increment",
                "time_increment",
                "scan_time",
                "range_min",
                "range_max",
            )
        },
        sec=h["stamp_sec"],
        nsec=h["stamp_nsec"],
        frame_id=h["frame_id"],
    )


def _scan_message(scan: Scan, store):
    header_cls = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    extra = {"seq": scan.seq} if store is ROS1_STORE else {}
    header = header_cls(stamp=time_cls(sec=scan.sec, nanosec=scan.nsec), frame_id=scan.frame_id, **extra)
    return store.types[SCAN](
        header=header,
        angle_min=scan.angle_min,
        angle_max=scan.angle_max,
        angle_increment=scan.angle_increment,
        time_increment=scan.time_increment,
        scan_time=scan.scan_time,
        range_min=scan.range_min,
        range_max=scan.range_max,
        ranges=np.array(scan.ranges, dtype=np.float32),
        intensities=np.array(scan.intensities, dtype=np.float32),
    )


def serialize(msg, msgtype: str, encoding: str) -> bytes:
    if encoding == "ros1":
        return bytes(ROS1_STORE.serialize_ros1(msg, msgtype))
    return bytes(ROS2_STORE.serialize_cdr(msg, msgtype))


def serialize_scan(scan: Scan, encoding: str) -> bytes:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    return serialize(_scan_message(scan, store), SCAN, encoding)


def _other_messages(encoding: str, t0: int) -> list[tuple[str, str, int, Any]]:
    """A few non-scan messages: tf, a string, an odometry, so copies of other types are checked too."""
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    T = store.types
    extra = {"seq": 0} if store is ROS1_STORE else {}
    out = []
    for k in range(3):
        stamp = T["builtin_interfaces/msg/Time"](sec=(t0 // 10**9) + k, nanosec=0)
        header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom", **extra)
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=header,
            child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=0.1 * k, y=0.0, z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        out.append(("/tf", "tf2_msgs/msg/TFMessage", t0 + k * 10**9, T["tf2_msgs/msg/TFMessage"](transforms=[tf])))
        out.append(("/chatter", "std_msgs/msg/String", t0 + k * 10**9 + 5, T["std_msgs/msg/String"](data=f"hello {k}")))
    return out


def tf_messages(transforms: list[dict], encoding: str, first_log_time: int) -> list[tuple[str, str, int, Any]]:
    """Parity-vector transforms as /tf_static (all static ones in one message) and /tf messages.

    All are logged at ``first_log_time``, ahead of the scans: the C++ harness put every transform into the
    filter's buffer before the first update(), and parity scans' log times are not their stamps.
    """
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    T = store.types
    extra = {"seq": 0} if store is ROS1_STORE else {}

    def stamped(tf: dict):
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=tf["stamp_sec"], nanosec=tf["stamp_nsec"]),
            frame_id=tf["parent"],
            **extra,
        )
        return T["geometry_msgs/msg/TransformStamped"](
            header=header,
            child_frame_id=tf["child"],
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=tf["x"], y=tf["y"], z=tf["z"]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=tf["qx"], y=tf["qy"], z=tf["qz"], w=tf["qw"]),
            ),
        )

    out = []
    static = [stamped(tf) for tf in transforms if tf["static"]]
    if static:
        out.append(
            ("/tf_static", "tf2_msgs/msg/TFMessage", first_log_time, T["tf2_msgs/msg/TFMessage"](transforms=static))
        )
    for tf in transforms:
        if not tf["static"]:
            msg = T["tf2_msgs/msg/TFMessage"](transforms=[stamped(tf)])
            out.append(("/tf", "tf2_msgs/msg/TFMessage", first_log_time, msg))
    return out


def write_recording(
    path: Path,
    family: str,
    detail: str,
    scans: list[Scan],
    topic: str = "/scan",
    others: bool = True,
    log_times: list[int] | None = None,
    transforms: list[dict] | None = None,
    more_scans: dict[str, list[Scan]] | None = None,
    extra_messages: list[tuple[str, str, int, Any]] | None = None,
    chunk_size: int = 1024 * 1024,
    latched: tuple[str, ...] = ("/tf_static",),
) -> Path:
    """Write ``scans`` on ``topic`` (plus a few other topics) as a real recording of the given kind.

    ``detail`` is the message encoding for MCAP (cdr/ros1), the chunk compression for ROS1 bags
    (none/bz2/lz4) and the storage for ROS 2 bags (sqlite3/mcap). Scan log times are the scans'
    stamps unless ``log_times`` is given. ``transforms`` (parity-vector form) go on /tf_static and /tf.
    ``more_scans`` adds other scan topics (log time = stamp); ``extra_messages`` (topic, type, log time,
    rosbags message) anything else. ``latched`` topics are latched (ROS1), transient-local (ROS 2).
    """
    encoding = encoding_of(family, detail)
    times = log_times or [s.sec * 10**9 + s.nsec for s in scans]
    messages = [
        (topic, SCAN, t, _scan_message(s, ROS1_STORE if encoding == "ros1" else ROS2_STORE))
        for s, t in zip(scans, times, strict=True)
    ]
    for other_topic, other in (more_scans or {}).items():
        store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
        messages += [(other_topic, SCAN, s.sec * 10**9 + s.nsec, _scan_message(s, store)) for s in other]
    messages += extra_messages or []
    first = min(times) if times else 10**9
    if transforms:  # first, so that the stable sort keeps them ahead of a scan at the same log time
        messages = tf_messages(transforms, encoding, first) + messages
    if others:
        messages += _other_messages(encoding, first)
    messages.sort(key=lambda m: m[2])
    if family == "mcap":
        _write_mcap(path, messages, encoding, chunk_size, latched)
    elif family == "rosbag1":
        _write_bag1(path, messages, detail, chunk_size, latched)
    else:
        _write_bag2(path, messages, detail, latched)
    return path


def _write_mcap(path: Path, messages, encoding: str, chunk_size: int, latched=("/tf_static",)) -> None:
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    with path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD, chunk_size=chunk_size)
        writer.start(profile="ros1" if encoding == "ros1" else "ros2", library="tests")
        channels: dict[str, int] = {}
        for topic, msgtype, t, msg in messages:
            if topic not in channels:
                name = denormalize_msgtype(msgtype) if encoding == "ros1" else msgtype
                msgdef = store.generate_msgdef(msgtype, ros_version=1 if encoding == "ros1" else 2)[0]
                schema = writer.register_schema(name, "ros1msg" if encoding == "ros1" else "ros2msg", msgdef.encode())
                if encoding == "ros1":
                    meta = {"callerid": "/tests"} | ({"latching": "true"} if topic in latched else {})
                else:
                    meta = {"offered_qos_profiles": LATCHED_QOS_TEXT if topic in latched else ""}
                channels[topic] = writer.register_channel(topic, encoding, schema, meta)
            writer.add_message(channels[topic], t, serialize(msg, msgtype, encoding), t + 1, sequence=7)
        writer.add_metadata("robot", {"name": "testbot", "site": "lab"})
        writer.add_attachment(create_time=5, log_time=6, name="calib.yaml", media_type="text/yaml", data=b"a: 1\n")
        writer.finish()


def _write_bag1(path: Path, messages, compression: str, chunk_size: int = 1 << 20, latched=("/tf_static",)) -> None:
    writer = Bag1Writer(path)
    writer.chunk_threshold = chunk_size
    if compression != "none":
        writer.set_compression(Bag1Writer.CompressionFormat[compression.upper()])
    with writer:
        connections = {}
        for topic, msgtype, t, msg in messages:
            if topic not in connections:
                latching = 1 if topic in latched else None
                connections[topic] = writer.add_connection(
                    topic, msgtype, typestore=ROS1_STORE, callerid="/recorder", latching=latching
                )
            writer.write(connections[topic], t, serialize(msg, msgtype, "ros1"))


def _write_bag2(path: Path, messages, storage: str, latched=("/tf_static",)) -> None:
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Bag2Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {}
        for topic, msgtype, t, msg in messages:
            if topic not in connections:
                qos = [_qos(transient_local=topic in latched)]
                connections[topic] = writer.add_connection(
                    topic, msgtype, typestore=ROS2_STORE, offered_qos_profiles=qos
                )
            writer.write(connections[topic], t, serialize(msg, msgtype, "cdr"))


def _qos(transient_local: bool):
    """A rosbag2 offered QoS profile (reliable; transient-local for latched-like topics)."""
    return parse_qos(
        [
            {
                "history": 3,
                "depth": 0,
                "reliability": 1,
                "durability": 1 if transient_local else 2,
                "deadline": {"sec": 2147483647, "nsec": 4294967295},
                "lifespan": {"sec": 2147483647, "nsec": 4294967295},
                "liveliness": 1,
                "liveliness_lease_duration": {"sec": 2147483647, "nsec": 4294967295},
                "avoid_ros_namespace_conventions": False,
            }
        ]
    )[0]


# rosbag2's own QoS text of a transient-local publisher (metadata version 9, as an MCAP channel holds it)
LATCHED_QOS_TEXT = (
    "- history: keep_last\n  depth: 1\n  reliability: reliable\n  durability: transient_local\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)


@dataclass
class Stored:
    """One message read back by an independent reader."""

    topic: str
    msgtype: str
    log_time: int
    data: bytes
    publish_time: int
    connection: dict


def read_back(path: Path) -> list[Stored]:
    """Every message of a recording, via mcap's reader (with its summary) or rosbags."""
    if path.is_dir():
        with Bag2Reader(path) as reader:
            return [
                Stored(
                    c.topic,
                    c.msgtype,
                    t,
                    bytes(d),
                    t,
                    {"qos": c.ext.offered_qos_profiles, "format": c.ext.serialization_format, "msgdef": c.msgdef.data},
                )
                for c, t, d in reader.messages()
            ]
    head = path.read_bytes()[:8]
    if head.startswith(b"\x89MCAP"):
        with path.open("rb") as stream:
            reader = make_reader(stream)
            return [
                Stored(
                    ch.topic,
                    sc.name if sc else "",
                    m.log_time,
                    bytes(m.data),
                    m.publish_time,
                    {
                        "metadata": dict(ch.metadata),
                        "encoding": ch.message_encoding,
                        "schema": (sc.name, sc.encoding, sc.data) if sc else None,
                        "sequence": m.sequence,
                    },
                )
                for sc, ch, m in reader.iter_messages(log_time_order=False)
            ]
    with Bag1Reader(path) as reader:
        return [
            Stored(
                c.topic,
                c.msgtype,
                t,
                bytes(d),
                t,
                {"callerid": c.ext.callerid, "latching": c.ext.latching, "md5": c.digest, "msgdef": c.msgdef.data},
            )
            for c, t, d in reader.messages()
        ]


def decode_scan(data: bytes, encoding: str):
    """A LaserScan payload deserialised by rosbags."""
    if encoding == "ros1":
        return ROS1_STORE.deserialize_ros1(data, SCAN)
    return ROS2_STORE.deserialize_cdr(data, SCAN)


def encoding_of(family: str, detail: str) -> str:
    return "ros1" if family == "rosbag1" or (family == "mcap" and detail == "ros1") else "cdr"


def output_name(family: str, stem: str = "out") -> str:
    return {"mcap": f"{stem}.mcap", "rosbag1": f"{stem}.bag", "rosbag2": stem}[family]


def float32(value: float) -> float:
    return float(np.float32(value)) if math.isfinite(value) else value
