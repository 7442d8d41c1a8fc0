"""Message bytes across encodings: scanbatch's LaserScan splice against rosbags' own converters, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recordings import ROS1_STORE, ROS2_STORE, SCAN, Scan, _scan_message, serialize_scan

from scanbatch.convert import MessageConversionError
from scanbatch.convert.messages import rosbags_converter, scan_cdr_to_ros1, scan_ros1_to_cdr
from scanbatch.convert.types import own_types, wire_store

ROS1_TEXT = ROS1_STORE.generate_msgdef(SCAN, ros_version=1)[0]


@pytest.fixture(scope="module")
def store():
    types, _ = own_types("sensor_msgs/LaserScan", ROS1_TEXT, "ros1msg", "ros1")
    return wire_store(types, SCAN)


scans = st.builds(
    Scan,
    ranges=st.lists(st.floats(width=32, allow_nan=True), max_size=40),
    intensities=st.lists(st.floats(width=32, allow_nan=False), max_size=5),
    frame_id=st.text(max_size=9),
    sec=st.integers(0, 2**31 - 1),
    nsec=st.integers(0, 10**9 - 1),
    seq=st.integers(0, 2**32 - 1),
)


@settings(max_examples=150, deadline=None)
@given(scan=scans)
def test_splice_equals_rosbags_both_ways(scan, store):
    ros1 = serialize_scan(scan, "ros1")
    cdr = scan_ros1_to_cdr(ros1)
    assert cdr == bytes(store.ros1_to_cdr(ros1, SCAN)) == serialize_scan(scan, "cdr")
    back = scan_cdr_to_ros1(cdr, rosbags_converter(store, SCAN, to_cdr=False))
    assert back == bytes(store.cdr_to_ros1(cdr, SCAN))
    assert back[4:] == ros1[4:] and back[:4] == b"\0\0\0\0"  # header.seq is 0, as rosbags writes it


def test_big_endian_cdr_goes_through_rosbags(store):
    scan = Scan(ranges=[1.0, 2.5, float("inf")], intensities=[3.0], frame_id="laser_front", seq=9)
    big = bytes(ROS2_STORE.serialize_cdr(_scan_message(scan, ROS2_STORE), SCAN, little_endian=False))
    ros1 = scan_cdr_to_ros1(big, rosbags_converter(store, SCAN, to_cdr=False))
    assert ros1[4:] == serialize_scan(scan, "ros1")[4:]


def test_other_types_go_through_rosbags_both_ways():
    from recordings import _other_messages

    for topic, msgtype, _, msg in _other_messages("ros1", 10**18):
        text = ROS1_STORE.generate_msgdef(msgtype, ros_version=1)[0]
        types, _ = own_types(msgtype, text, "ros1msg", "ros1")
        store = wire_store(types, msgtype)
        ros1 = bytes(ROS1_STORE.serialize_ros1(msg, msgtype))
        cdr = rosbags_converter(store, msgtype, to_cdr=True)(ros1)
        decoded = ROS2_STORE.deserialize_cdr(cdr, msgtype)
        if topic == "/tf":
            theirs, ours = decoded.transforms[0], msg.transforms[0]
            assert theirs.child_frame_id == ours.child_frame_id and theirs.header.frame_id == ours.header.frame_id
            assert theirs.transform.translation.x == ours.transform.translation.x
        else:
            assert decoded.data == msg.data
        assert rosbags_converter(store, msgtype, to_cdr=False)(cdr) == ros1  # seq was 0 already


@pytest.mark.parametrize("payload", [b"", b"\0" * 7, serialize_scan(Scan(ranges=[1.0, 2.0]), "ros1")[:-3]])
def test_a_message_that_does_not_decode_is_an_error_not_garbage(payload, store):
    with pytest.raises(MessageConversionError):
        scan_ros1_to_cdr(payload)
    with pytest.raises(MessageConversionError):
        rosbags_converter(store, SCAN, to_cdr=True)(payload)
    with pytest.raises(MessageConversionError):
        scan_cdr_to_ros1(b"\0\1\0\0" + payload, rosbags_converter(store, SCAN, to_cdr=False))


def test_splice_keeps_nan_payloads_bit_exact():
    scan = Scan(ranges=[float("nan"), -0.0, np.float32(1e-45).item()])
    ros1 = serialize_scan(scan, "ros1")
    assert scan_cdr_to_ros1(scan_ros1_to_cdr(ros1), lambda d: b"")[4:] == ros1[4:]
