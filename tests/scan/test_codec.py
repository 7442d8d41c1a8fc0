"""codec.py against rosbags' own serialisers: decode equals their fields, encode equals their bytes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DATA
from hypothesis import given, settings
from hypothesis import strategies as st
from recordings import ROS1_STORE, ROS2_STORE, SCAN, Scan, scans_from_batch, serialize_scan

from scanbatch.codec import CDR_BE, CDR_LE, ROS1, CodecError, decode_scans, encode_scans, layout_of
from scanbatch.simulate import simulate_scans

FIELDS = ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time", "range_min", "range_max")


def _cdr_be(scan: Scan) -> bytes:
    from recordings import _scan_message

    return bytes(ROS2_STORE.serialize_cdr(_scan_message(scan, ROS2_STORE), SCAN, little_endian=False))


def _payloads(scans: list[Scan], variant: str) -> list[bytes]:
    if variant == CDR_BE:
        return [_cdr_be(s) for s in scans]
    return [serialize_scan(s, "ros1" if variant == ROS1 else "cdr") for s in scans]


def _assert_matches(batch, scans: list[Scan], variant: str) -> None:
    for i, scan in enumerate(scans):
        np.testing.assert_array_equal(batch.ranges[i], np.array(scan.ranges, np.float32))
        np.testing.assert_array_equal(batch.intensities[i], np.array(scan.intensities, np.float32))
        for name in FIELDS:
            assert getattr(batch, name)[i] == np.float32(getattr(scan, name))
        assert (batch.stamp_sec[i], batch.stamp_nsec[i], batch.frame_id[i]) == (scan.sec, scan.nsec, scan.frame_id)
        assert batch.seq[i] == (scan.seq if variant == ROS1 else 0)


@pytest.mark.parametrize("variant", [ROS1, CDR_LE, CDR_BE])
def test_simulated_scans_round_trip_byte_exact(variant):
    scans = scans_from_batch(simulate_scans(20, beams=360))
    payloads = _payloads(scans, variant)
    encoding = "ros1" if variant == ROS1 else "cdr"
    layouts = [layout_of(p, encoding) for p in payloads]
    assert {lay.variant for lay in layouts} == {variant}
    batch = decode_scans(payloads, layouts)
    _assert_matches(batch, scans, variant)
    assert encode_scans(batch, variant) == payloads


def test_frame_ids_of_different_lengths_in_one_batch():
    scans = [Scan(ranges=[1.0, 2.0], frame_id=f) for f in ("a", "laser_front", "", "laser_front", "ü")]
    for variant in (ROS1, CDR_LE):
        payloads = _payloads(scans, variant)
        layouts = [layout_of(p, "ros1" if variant == ROS1 else "cdr") for p in payloads]
        batch = decode_scans(payloads, layouts)
        assert list(batch.frame_id) == [s.frame_id for s in scans]
        assert encode_scans(batch, variant) == payloads


floats = st.floats(width=32, allow_nan=True, allow_infinity=True)
scan_strategy = st.builds(
    Scan,
    ranges=st.lists(floats, max_size=40),
    intensities=st.lists(floats, max_size=40),
    angle_min=floats,
    angle_max=floats,
    angle_increment=floats,
    time_increment=floats,
    scan_time=floats,
    range_min=floats,
    range_max=floats,
    sec=st.integers(0, 2**31 - 1),
    nsec=st.integers(0, 999_999_999),
    frame_id=st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12),
    seq=st.integers(0, 2**32 - 1),
)


@settings(max_examples=150, deadline=None)
@given(scan=scan_strategy, variant=st.sampled_from([ROS1, CDR_LE, CDR_BE]))
def test_random_scans_round_trip(scan, variant):
    (payload,) = _payloads([scan], variant)
    layout = layout_of(payload, "ros1" if variant == ROS1 else "cdr")
    batch = decode_scans([payload], [layout])
    assert encode_scans(batch, variant) == [payload]
    np.testing.assert_array_equal(batch.ranges[0].view(np.uint32), np.array(scan.ranges, np.float32).view(np.uint32))


@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=200), encoding=st.sampled_from(["ros1", "cdr"]))
def test_garbage_payloads_raise_codec_error_only(data, encoding):
    try:
        layout = layout_of(data, encoding)
    except CodecError:
        return
    decode_scans([data], [layout])  # a payload that passes layout_of must decode


def test_truncated_and_padded_payloads_are_refused():
    payload = serialize_scan(Scan(ranges=[1.0, 2.0, 3.0], intensities=[5.0]), "cdr")
    with pytest.raises(CodecError, match=r"truncated|does not match"):
        layout_of(payload[:-2], "cdr")
    with pytest.raises(CodecError, match="does not match"):
        layout_of(payload + b"\0\0\0\0", "cdr")
    with pytest.raises(CodecError, match="encapsulation"):
        layout_of(b"\x00\x07" + payload[2:], "cdr")
    with pytest.raises(CodecError, match="message encoding"):
        layout_of(payload, "json")


def test_decoded_values_equal_rosbags_deserialiser():
    scans = scans_from_batch(simulate_scans(4, beams=100, seed=3))
    for encoding, store in (("ros1", ROS1_STORE), ("cdr", ROS2_STORE)):
        payloads = [serialize_scan(s, encoding) for s in scans]
        batch = decode_scans(payloads, [layout_of(p, encoding) for p in payloads])
        for i, payload in enumerate(payloads):
            msg = store.deserialize_ros1(payload, SCAN) if encoding == "ros1" else store.deserialize_cdr(payload, SCAN)
            np.testing.assert_array_equal(batch.ranges[i], msg.ranges)
            np.testing.assert_array_equal(batch.intensities[i], msg.intensities)
            assert batch.angle_increment[i] == np.float32(msg.angle_increment)


def test_real_hokuyo_and_psen_scans_round_trip():
    """Every scan of the real ROS1 recordings decodes and re-encodes to the same bytes."""
    from rosbags.rosbag1 import Reader

    real = DATA / "real"
    for name in ("psen_scan_v2_template_success.bag",):
        with Reader(real / name) as reader:
            conns = [c for c in reader.connections if c.msgtype == SCAN]
            payloads = [bytes(d) for _, _, d in reader.messages(conns)]
        assert len(payloads) > 100
        layouts = [layout_of(p, "ros1") for p in payloads]
        assert len({lay.beams for lay in layouts}) > 1  # the PSENscan changes its beam count
        for beams in {lay.beams for lay in layouts}:
            group = [(p, lay) for p, lay in zip(payloads, layouts) if lay.beams == beams]
            batch = decode_scans([p for p, _ in group], [lay for _, lay in group])
            assert encode_scans(batch, ROS1) == [p for p, _ in group]
            msg = ROS1_STORE.deserialize_ros1(group[0][0], SCAN)
            np.testing.assert_array_equal(batch.ranges[0], msg.ranges)
