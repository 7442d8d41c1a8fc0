"""Regenerate examples/docking/docking.mcap: 20 s of a robot docking at its charger, seen by a 360-beam lidar.

The room is 8 m x 6 m; the charger's plate stands 0.8 m before the east wall, 0.5 m wide. The robot drives
towards it (0-6 s), docks (6-14 s: it creeps up until its front touches the plate, /docking/active is true),
backs off (14-17 s) and waits. /scan at 20 Hz (laser frame, 0.2 m ahead of base_link), /tf odom -> base_link at
50 Hz, /tf_static base_link -> laser, and /docking/active (std_msgs/Bool) once a second and at each change, as a
docking action server publishes it. chain.yaml clears the box in front of the robot while docking only, so the
plate it docks against is no obstacle then, and is one the rest of the time.

Run: .venv/bin/python examples/docking/make_docking.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from mcap.writer import Writer
from rosbags.typesys import Stores, get_typestore

from scanbatch.codec import CDR_LE, encode_scans
from scanbatch.scan import NS, ScanBatch

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
START = 1_700_000_000.0
EXAMPLE = Path(__file__).with_name("docking.mcap")
ROOM = (-4.0, 4.0, -3.0, 3.0)
PLATE = (3.2, -0.25, 0.25)  # the charger's plate: x, y from, y to
LASER_X = 0.2  # the laser, ahead of base_link
DOCKING = (6.0, 14.0)  # /docking/active is true in [6 s, 14 s)
RATE, BEAMS, SECONDS = 20.0, 360, 20.0


def base_x(t: np.ndarray) -> np.ndarray:
    """base_link's x in odom: drive, creep up to the plate (front 0.05 m from it), back off, wait."""
    contact = PLATE[0] - LASER_X - 0.25
    return np.interp(t, [0.0, 6.0, 12.0, 14.0, 17.0, SECONDS], [0.0, 1.5, contact, contact, 1.8, 1.8])


def _ranges(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Distance from the laser to the walls or the plate along each beam (the robot drives straight, yaw 0)."""
    angles = -math.pi + (2 * math.pi / BEAMS) * np.arange(BEAMS)
    dx, dy = np.cos(angles)[None, :], np.sin(angles)[None, :]
    ox, oy = base_x(t)[:, None] + LASER_X, np.zeros((len(t), 1))
    x0, x1, y0, y1 = ROOM
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 0, (x1 - ox) / dx, (x0 - ox) / dx)
        ty = np.where(dy > 0, (y1 - oy) / dy, (y0 - oy) / dy)
        depth = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
        px, plo, phi = PLATE
        tp = np.where(dx > 0, (px - ox) / dx, np.inf)
        hit_y = oy + tp * dy
        on_plate = (tp > 0) & (hit_y >= plo) & (hit_y <= phi)
    depth = np.where(on_plate, np.minimum(depth, tp), depth)
    return (depth + rng.normal(0.0, 0.005, depth.shape)).astype(np.float32)


def _scans(times: np.ndarray) -> ScanBatch:
    batch = ScanBatch.empty(len(times), BEAMS, 0)
    batch.ranges[:] = _ranges(times - START, np.random.default_rng(16))
    increment = np.float32(2 * math.pi / BEAMS)
    batch.angle_min[:] = np.float32(-math.pi)
    batch.angle_increment[:] = increment
    batch.angle_max[:] = np.float32(-math.pi) + increment * (BEAMS - 1)
    batch.scan_time[:] = np.float32(1 / RATE)
    batch.time_increment[:] = np.float32(1 / RATE / BEAMS)
    batch.range_min[:], batch.range_max[:] = np.float32(0.05), np.float32(12.0)
    batch.frame_id[:] = "laser"
    stamps = np.round(times * 1e9).astype(np.int64)
    batch.stamp_sec[:], batch.stamp_nsec[:] = stamps // NS, stamps % NS
    return batch


def _transform(t: float, parent: str, child: str, x: float, z: float = 0.0):
    sec = int(t)
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=parent
        ),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )


def main(path: Path = EXAMPLE) -> None:
    scan_times = START + np.arange(int(SECONDS * RATE)) / RATE
    payloads = encode_scans(_scans(scan_times), CDR_LE)
    tf_times = START + np.arange(int(SECONDS * 50)) / 50.0
    xs = base_x(tf_times - START)
    changes = [START + DOCKING[0], START + DOCKING[1]]
    dock_times = sorted({*(START + np.arange(int(SECONDS))), *changes})
    events = [(round(t * 1e9), 1, "scan", k) for k, t in enumerate(scan_times)]
    events += [(round(t * 1e9) + 1000, 0, "tf", k) for k, t in enumerate(tf_times)]  # 1 µs after its stamp
    events += [(round(t * 1e9) + 2000, 0, "dock", k) for k, t in enumerate(dock_times)]
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="scanbatch examples")

        def channel(topic: str, msgtype: str) -> int:
            text = STORE.generate_msgdef(msgtype, ros_version=2)[0]
            return writer.register_channel(topic, "cdr", writer.register_schema(msgtype, "ros2msg", text.encode()))

        scan_ch = channel("/scan", "sensor_msgs/msg/LaserScan")
        tf_ch = channel("/tf", "tf2_msgs/msg/TFMessage")
        static_ch = channel("/tf_static", "tf2_msgs/msg/TFMessage")
        dock_ch = channel("/docking/active", "std_msgs/msg/Bool")
        tf_type = "tf2_msgs/msg/TFMessage"
        t0 = round(START * 1e9)
        static = T[tf_type](transforms=[_transform(START, "base_link", "laser", LASER_X, 0.3)])
        writer.add_message(static_ch, t0, bytes(STORE.serialize_cdr(static, tf_type)), t0)
        for log_time, _, kind, k in sorted(events):
            if kind == "scan":
                data = payloads[k]
                ch = scan_ch
            elif kind == "tf":
                msg = T[tf_type](transforms=[_transform(tf_times[k], "odom", "base_link", float(xs[k]))])
                data, ch = bytes(STORE.serialize_cdr(msg, tf_type)), tf_ch
            else:
                docking = START + DOCKING[0] <= dock_times[k] < START + DOCKING[1]
                data = bytes(STORE.serialize_cdr(T["std_msgs/msg/Bool"](data=docking), "std_msgs/msg/Bool"))
                ch = dock_ch
            writer.add_message(ch, log_time, data, log_time)
        writer.finish()


if __name__ == "__main__":
    main()
