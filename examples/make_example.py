"""Regenerate examples/office.mcap: 10 s of a simulated 720-beam lidar at 40 Hz in an office room.

Scans come from scanbatch.simulate (noise, NaN dropouts, speckles, mixed pixels at depth edges), plus
a matt black cabinet on the north wall that sends most beams no echo: those read +inf ("no return",
REP 117), the gaps InterpolationFilter is for. /tf (odom -> base_link, 50 Hz) follows the laser's
path and /tf_static holds base_link -> laser. Run: .venv/bin/python examples/make_example.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from mcap.writer import Writer
from rosbags.typesys import Stores, get_typestore

from scanbatch.codec import CDR_LE, encode_scans
from scanbatch.simulate import pose_at, simulate_scans

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
START = 1_700_000_000.0


def _transform(t: float, parent: str, child: str, x: float, y: float, z: float, yaw: float):
    sec = int(t)
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=parent
        ),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        ),
    )


EXAMPLE = Path(__file__).with_name("office.mcap")
CABINET = (-1.0, 0.5, 4.0)  # x from, x to, y: a matt black cabinet front on the north wall (ROOM's y max)
NO_ECHO = 0.35  # the share of the beams on it that come back with no echo


def _no_echo_from_the_cabinet(scans, times: np.ndarray) -> None:
    """Beams that hit the cabinet read +inf (no return) with probability NO_ECHO, intensity 0."""
    x, y, yaw = pose_at(times)
    angles = yaw[:, None] + scans.angle_min[:, None] + scans.angle_increment[:, None] * np.arange(scans.beams)
    with np.errstate(invalid="ignore"):
        hit_x = x[:, None] + scans.ranges * np.cos(angles)
        hit_y = y[:, None] + scans.ranges * np.sin(angles)
        x0, x1, wall = CABINET
        on_cabinet = (np.abs(hit_y - wall) < 0.05) & (hit_x > x0) & (hit_x < x1)
    lost = on_cabinet & (np.random.default_rng(1).random(on_cabinet.shape) < NO_ECHO)
    scans.ranges[lost] = np.inf
    scans.intensities[lost] = 0.0


def main(path: Path = EXAMPLE, seconds: float = 10.0) -> None:
    rate = 40.0
    scans = simulate_scans(int(seconds * rate), beams=720, rate=rate, start=START)
    _no_echo_from_the_cabinet(scans, np.arange(len(scans)) / rate)
    payloads = encode_scans(scans, CDR_LE)
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="scanbatch examples")

        def channel(topic: str, msgtype: str) -> int:
            schema = writer.register_schema(
                msgtype, "ros2msg", STORE.generate_msgdef(msgtype, ros_version=2)[0].encode()
            )
            return writer.register_channel(topic, "cdr", schema)

        scan_ch = channel("/scan", "sensor_msgs/msg/LaserScan")
        tf_ch = channel("/tf", "tf2_msgs/msg/TFMessage")
        static_ch = channel("/tf_static", "tf2_msgs/msg/TFMessage")
        tf_type = "tf2_msgs/msg/TFMessage"
        static = T[tf_type](transforms=[_transform(START, "base_link", "laser", 0.2, 0.0, 0.3, 0.0)])
        t0 = int(START * 1e9)
        writer.add_message(static_ch, t0, bytes(STORE.serialize_cdr(static, tf_type)), t0)
        tf_times = START + np.arange(int(seconds * 50)) / 50.0
        x, y, yaw = pose_at(tf_times - START)
        events = [(round(t * 1e9), "tf", k) for k, t in enumerate(tf_times)]
        events += [
            (int(s) * 10**9 + int(n), "scan", k) for k, (s, n) in enumerate(zip(scans.stamp_sec, scans.stamp_nsec))
        ]
        for log_time, kind, k in sorted(events):
            if kind == "scan":
                writer.add_message(scan_ch, log_time, payloads[k], log_time)
            else:
                msg = T[tf_type](transforms=[_transform(tf_times[k], "odom", "base_link", x[k], y[k], 0.0, yaw[k])])
                writer.add_message(tf_ch, log_time, bytes(STORE.serialize_cdr(msg, tf_type)), log_time)
        writer.finish()


if __name__ == "__main__":
    main()
