"""Scans as their recording defines them (issue 12 items 8 and 9): another LaserScan definition is read from its
own fields, never by the standard offsets; frame_id bytes come out as they went in."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hostile import (
    bag_bytes,
    bag_chunk,
    bag_connection,
    bag_message,
    chunk_of,
    mcap_bytes,
    message,
    message_indexes,
    scan_channel,
    scan_schema,
)
from recordings import ROS1_STORE, ROS2_STORE, SCAN, Scan, read_back, serialize_scan
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.store import Typestore

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
RANGES = [1.0, 5.0, 2.0, 6.0]
INTENSITIES = [10.0, 20.0, 30.0, 40.0]


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _odd_store(encoding: str, swap: str) -> tuple[Typestore, str]:
    """A typestore whose LaserScan has its fields changed by ``swap`` (old -> new text), and its definition."""
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    text = store.generate_msgdef(SCAN, ros_version=1 if encoding == "ros1" else 2)[0]
    old, new = swap.split(" -> ")
    odd = text.replace(old.replace("|", "\n"), new.replace("|", "\n"))
    assert odd != text
    own = Typestore()
    own.register(get_types_from_msg(odd, SCAN))
    own.register({n: store.fielddefs[n] for n in ("builtin_interfaces/msg/Time",) if n not in own.fielddefs})
    return own, odd


def _odd_payloads(own: Typestore, encoding: str, count: int) -> list[bytes]:
    standard = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    out = []
    for k in range(count):
        data = serialize_scan(Scan(ranges=RANGES, intensities=INTENSITIES, sec=100 + k), encoding)
        scan = standard.deserialize_ros1(data, SCAN) if encoding == "ros1" else standard.deserialize_cdr(data, SCAN)
        values = {f.name: getattr(scan, f.name) for f in dataclasses.fields(scan)}
        values |= {"range_max_extra": 7.5, "strengths": scan.intensities}
        fields = own.types[SCAN].__dataclass_fields__
        kept = {name: value for name, value in values.items() if name in fields}
        if dict(own.fielddefs[SCAN][1])["ranges"][1][0][1][0] == "float64":
            kept["ranges"] = kept["ranges"].astype("float64")
        odd = own.types[SCAN](**kept)
        out.append(bytes(own.serialize_ros1(odd, SCAN) if encoding == "ros1" else own.serialize_cdr(odd, SCAN)))
    return out


def _mcap(path, encoding: str, definition: str | None, payloads: list[bytes]):
    records = [message(p, 10**9 + k) for k, p in enumerate(payloads)]
    chunk, _ = chunk_of(records)
    channel = scan_channel(encoding=encoding)
    path.write_bytes(mcap_bytes(scan_schema(encoding, definition), channel, chunk, *message_indexes(records)))
    return path


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@pytest.mark.parametrize(
    "swap",
    [
        "float32[] ranges|float32[] intensities -> float32[] intensities|float32[] ranges",
        "float32[] ranges -> float64[] ranges",
        "float32 range_max -> float32 range_max|float32 range_max_extra",
    ],
    ids=["intensities before ranges", "float64 ranges", "an extra field"],
)
def test_another_laserscan_definition_is_read_from_its_own_fields(tmp_path, chain, run_cli, encoding, swap):
    """The chain sees the scans' real ranges: its output, read with the recording's definition, holds what the
    same chain gives on the same scans in the standard definition."""
    own, definition = _odd_store(encoding, swap)
    payloads = _odd_payloads(own, encoding, 3)
    source = _mcap(tmp_path / "odd.mcap", encoding, definition, payloads)
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    standard_payloads = [
        serialize_scan(Scan(ranges=RANGES, intensities=INTENSITIES, sec=100 + k), encoding) for k in range(3)
    ]
    standard = _mcap(tmp_path / "standard.mcap", encoding, None, standard_payloads)
    assert run_cli("filter", standard, tmp_path / "standard_out.mcap", "--chain", chain).exit_code == 0
    store = ROS1_STORE if encoding == "ros1" else ROS2_STORE
    expected = [m.data for m in read_back(tmp_path / "standard_out.mcap") if m.topic == "/scan_filtered"]
    stored = read_back(output)
    assert [m.data for m in stored if m.topic == "/scan"] == payloads  # the originals, untouched
    filtered = [m for m in stored if m.topic == "/scan_filtered"]
    assert len(filtered) == 3 == len(expected)
    for m, want in zip(filtered, expected, strict=True):
        assert m.connection["schema"][2] == definition.encode()  # written in the recording's own definition
        scan = own.deserialize_ros1(m.data, SCAN) if encoding == "ros1" else own.deserialize_cdr(m.data, SCAN)
        reference = store.deserialize_ros1(want, SCAN) if encoding == "ros1" else store.deserialize_cdr(want, SCAN)
        assert _values(scan.ranges) == _values(reference.ranges) != _values(RANGES)  # filtered, as the standard
        assert _values(scan.intensities) == _values(INTENSITIES)
        assert scan.angle_min == reference.angle_min and scan.header.stamp.sec == reference.header.stamp.sec
        if "extra" in swap:
            assert scan.range_max_extra == 7.5


def _values(array) -> list:
    return ["nan" if math.isnan(v) else float(v) for v in array]


def test_a_definition_lacking_a_laserscan_field_is_copied_with_a_word(tmp_path, chain, run_cli):
    own, definition = _odd_store("cdr", "float32[] intensities -> float32[] strengths")
    payloads = _odd_payloads(own, "cdr", 3)
    source = _mcap(tmp_path / "odd.mcap", "cdr", definition, payloads)
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "definition lacks intensities, so its scans cannot be filtered" in result.stderr
    assert "its scans are copied, not filtered" in result.stderr
    assert [m.data for m in read_back(output)] == payloads


def _with_frame(encoding: str, frame: bytes) -> bytes:
    """A scan whose frame_id is ``frame`` exactly (patched over a placeholder of the same length)."""
    placeholder = "x" * len(frame)
    data = serialize_scan(Scan(ranges=RANGES, intensities=INTENSITIES, frame_id=placeholder), encoding)
    assert data.count(placeholder.encode()) == 1
    return data.replace(placeholder.encode(), frame)


FRAMES = [b"laser\x00", b"las\xe9r", b"\xff\xfe", b"base\x00\x00link"]


@pytest.mark.parametrize("family", ["mcap-cdr", "mcap-ros1", "rosbag1"])
def test_frame_id_bytes_come_out_as_they_went_in(tmp_path, chain, run_cli, family):
    """Invalid UTF-8 became U+FFFD and a trailing NUL was dropped in the filtered scans."""
    encoding = "cdr" if family == "mcap-cdr" else "ros1"
    payloads = [_with_frame(encoding, frame) for frame in FRAMES] + [_with_frame(encoding, FRAMES[1])] * 2
    if family == "rosbag1":
        content = bag_connection(0, "/scan") + b"".join(bag_message(0, p, 10**9 + k) for k, p in enumerate(payloads))
        source = tmp_path / "in.bag"
        source.write_bytes(bag_bytes(bag_chunk(content)))
        output = tmp_path / "out.bag"
    else:
        records = [message(p, 10**9 + k) for k, p in enumerate(payloads)]
        chunk, _ = chunk_of(records)
        source = tmp_path / "in.mcap"
        channel = scan_channel(encoding=encoding)
        source.write_bytes(mcap_bytes(scan_schema(encoding), channel, chunk, *message_indexes(records)))
        output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    filtered = {m.log_time: m.data for m in read_back(output) if m.topic == "/scan_filtered"}
    assert sorted(filtered) == [10**9 + k for k in range(len(payloads))]
    for k, original in enumerate(payloads):
        size = int.from_bytes(original[12:16], "little")  # frame_id follows its length, at byte 16 in both encodings
        assert filtered[10**9 + k][12 : 16 + size] == original[12 : 16 + size]


@pytest.mark.parametrize("full", [True, False], ids=["full pass", "summary"])
def test_info_reads_another_definition_from_its_fields_and_prints_any_frame_id(tmp_path, run_cli, full):
    """info measured scans by the standard offsets too (intensities taken for ranges), and printed frame_id text
    that is not UTF-8 to a strict stdout."""
    own, definition = _odd_store(
        "cdr", "float32[] ranges|float32[] intensities -> float32[] intensities|float32[] ranges"
    )
    standard = ROS2_STORE.deserialize_cdr(serialize_scan(Scan(ranges=RANGES, intensities=[1.0, 2.0, 3.0]), "cdr"), SCAN)
    odd = own.types[SCAN](**{f.name: getattr(standard, f.name) for f in dataclasses.fields(standard)})
    source = _mcap(tmp_path / "odd.mcap", "cdr", definition, [bytes(own.serialize_cdr(odd, SCAN))])
    result = run_cli("info", source, *(["--full"] if full else []))
    assert result.exit_code == 0, result.output
    assert "4 beams" in result.stdout, result.stdout
    frames = tmp_path / "frames.mcap"
    _mcap(frames, "cdr", None, [_with_frame("cdr", b"las\xe9r")])
    result = run_cli("info", frames, "--full")
    assert result.exit_code == 0 and "las\ufffdr" in result.stdout, result.output
