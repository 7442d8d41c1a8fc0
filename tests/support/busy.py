"""A busy recording for the cut and conversion tests: 20 s of scans with moving transforms, static and latched
topics, and topics a cut may leave out, written by the libraries' own writers (see recordings.py)."""

from __future__ import annotations

import math
from pathlib import Path

from recordings import ROS1_STORE, ROS2_STORE, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

S = 10**9
T0 = 1_700_000_000 * S  # the recording's first log time: the first scan's, the /tf_static's and the first /map's
SECONDS = 20
SCAN_HZ = 10
LATCHED = ("/tf_static", "/map")
BOX_CHAIN = (  # frame-aware: it looks up base_link <- laser through odom's moving /tf for every scan
    "scan_filter_chain:\n- name: box\n  type: laser_filters/LaserScanBoxFilter\n  params:\n"
    "    box_frame: odom\n    min_x: -1.0\n    max_x: 1.0\n    min_y: -1.0\n    max_y: 1.0\n    min_z: -1.0\n"
    "    max_z: 1.0\n"
)
RANGE_CHAIN = (
    "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
)
MEDIAN_CHAIN = (  # stateful: each output scan is the median of the last 3 scans
    "scan_filter_chain:\n- name: m\n  type: laser_filters/LaserArrayFilter\n  params:\n"
    "    range_filter_chain:\n    - {name: m, type: filters/MultiChannelMedianFilterFloat,"
    " params: {number_of_observations: 3}}\n"
    "    intensity_filter_chain:\n    - {name: m, type: filters/MultiChannelMedianFilterFloat,"
    " params: {number_of_observations: 3}}\n"
)


def busy_recording(
    path: Path, family: str, detail: str, chunk_size: int = 40_000, only: tuple[int, int] | None = None
) -> Path:
    """/scan at 10 Hz (90 beams, frame laser), /tf odom->base_link at 20 Hz (moving), /tf_static base_link->laser,
    /map (latched, at 0 and 3 s), /status at 1 Hz and /camera/status at 5 Hz (std_msgs/String). ``only``: just
    the messages logged in [start, end) (ns since the epoch), a cut made without scanbatch."""
    encoding = "ros1" if family == "rosbag1" or (family == "mcap" and detail == "ros1") else "cdr"
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    n = SECONDS * SCAN_HZ
    scans = scans_from_batch(simulate_scans(n, beams=90, rate=SCAN_HZ, start=T0 / S, frame_id="laser", seed=4))
    for i, scan in enumerate(scans):
        scan.seq = i + 1
    extra = [("/tf_static", "tf2_msgs/msg/TFMessage", T0, _tf(store, "base_link", "laser", 0.2, T0))]
    extra += [("/map", "std_msgs/msg/String", T0 + k * 3 * S, _string(store, f"map {k}")) for k in (0, 1)]
    for k in range(SECONDS * 20 + 20):  # a second past the last scan
        t = T0 + k * S // 20
        extra.append(("/tf", "tf2_msgs/msg/TFMessage", t, _tf(store, "odom", "base_link", 0.05 * k / 20, t)))
    extra += [("/status", "std_msgs/msg/String", T0 + k * S + 1, _string(store, f"ok {k}")) for k in range(SECONDS)]
    extra += [("/camera/status", "std_msgs/msg/String", T0 + k * S // 5 + 2, _string(store, "c")) for k in range(100)]
    times = [s.sec * S + s.nsec for s in scans]
    if only is not None:
        kept = [i for i, t in enumerate(times) if only[0] <= t < only[1]]
        scans, times = [scans[i] for i in kept], [times[i] for i in kept]
        extra = [m for m in extra if only[0] <= m[2] < only[1]]
    return write_recording(
        path,
        family,
        detail,
        scans,
        others=False,
        log_times=times,
        extra_messages=extra,
        latched=LATCHED,
        chunk_size=chunk_size,
    )


def _string(store, text: str):
    return store.types["std_msgs/msg/String"](data=text)


def _tf(store, parent: str, child: str, x: float, stamp_ns: int):
    T = store.types
    extra = {"seq": 0} if store is ROS1_STORE else {}
    stamp = T["builtin_interfaces/msg/Time"](sec=stamp_ns // S, nanosec=stamp_ns % S)
    transform = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=parent, **extra),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(x / 2), w=math.cos(x / 2)),
        ),
    )
    return T["tf2_msgs/msg/TFMessage"](transforms=[transform])
