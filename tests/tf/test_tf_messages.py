"""TFMessage payloads (ros1, CDR both byte orders) decoded by scanbatch vs serialised by rosbags."""

from __future__ import annotations

import pytest
from recordings import ROS1_STORE, ROS2_STORE

from scanbatch.tf.messages import TfDecodeError, decode_tf

TFM = "tf2_msgs/msg/TFMessage"


def _message(store, transforms):
    T = store.types
    extra = {"seq": 7} if store is ROS1_STORE else {}
    out = []
    for parent, child, sec, nsec, xyz, q in transforms:
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=parent, **extra
        )
        out.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=header,
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
            )
        )
    return T[TFM](transforms=out)


TRANSFORMS = [
    ("odom", "base_link", 1_700_000_000, 123_456_789, (1.5, -2.25, 0.0), (0.0, 0.0, 0.38268343, 0.92387953)),
    ("base_link", "laser_frame_with_a_long_name", 3, 0, (0.2, 0.0, 0.31), (0.0, 0.0, 0.0, 1.0)),
    ("b", "c", 0, 999_999_999, (1e-300, -0.0, 7.0), (0.5, 0.5, 0.5, 0.5)),
]


def _expected(transforms):
    return [(p, c, s * 10**9 + ns, xyz, q) for p, c, s, ns, xyz, q in transforms]


@pytest.mark.parametrize("count", [0, 1, 3])
def test_ros1(count):
    data = bytes(ROS1_STORE.serialize_ros1(_message(ROS1_STORE, TRANSFORMS[:count]), TFM))
    assert [tuple(r) for r in decode_tf(data, "ros1")] == _expected(TRANSFORMS[:count])


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("count", [0, 1, 3])
def test_cdr(count, little_endian):
    msg = _message(ROS2_STORE, TRANSFORMS[:count])
    data = bytes(ROS2_STORE.serialize_cdr(msg, TFM, little_endian=little_endian))
    assert [tuple(r) for r in decode_tf(data, "cdr")] == _expected(TRANSFORMS[:count])


@pytest.mark.parametrize("encoding", ["ros1", "cdr"])
def test_damaged_payloads_raise(encoding):
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    msg = _message(store, TRANSFORMS)
    data = bytes(store.serialize_ros1(msg, TFM) if encoding == "ros1" else store.serialize_cdr(msg, TFM))
    for bad in (data[:-9], data[:3], data + b"\x00" * 8):
        with pytest.raises(TfDecodeError):
            decode_tf(bad, encoding)
    with pytest.raises(TfDecodeError):
        decode_tf(data, "json")
