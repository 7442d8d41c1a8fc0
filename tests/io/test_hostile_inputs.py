"""Hostile recordings built from a few records (issue 12 items 10 and 12): each gets a damage report or a usage
error, never ``internal error``, and what can be read is read."""

from __future__ import annotations

import struct

import pytest
from hostile import (
    bag_bytes,
    bag_chunk,
    bag_chunk_info,
    bag_connection,
    bag_index,
    bag_message,
    chunk_of,
    mcap_bytes,
    message,
    message_indexes,
    records_bytes,
    run_limited,
    scan_channel,
    scan_payload,
    scan_schema,
)
from mcap.records import Chunk, MessageIndex
from recordings import read_back

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _filtered(output) -> int:
    return sum(m.topic == "/scan_filtered" for m in read_back(output))


def _scan_chunk(t0: int, indexed: bool = True) -> list:
    records = [message(scan_payload(), t0 + k) for k in range(3)]
    chunk, _ = chunk_of(records, start=t0, end=t0 + 2)
    return [chunk, *(message_indexes(records) if indexed else [])]


def _no_internal_error(result) -> None:
    assert "internal error" not in result.stderr and "Traceback" not in result.output, result.output


# -- item 10: chunks without index that do not decompress, zero-filled tails ------------------------------


@pytest.mark.parametrize("indexed", [True, False])
def test_a_chunk_that_does_not_decompress_is_skipped_with_or_without_index(tmp_path, chain, run_cli, indexed):
    good, _ = chunk_of([message(scan_payload(), 10**9)])
    broken = Chunk(
        message_start_time=good.message_start_time,
        message_end_time=good.message_end_time,
        uncompressed_size=good.uncompressed_size,
        uncompressed_crc=good.uncompressed_crc,
        compression="zstd",
        data=good.data[:8] + b"\xff" * (len(good.data) - 8),
    )
    index = [MessageIndex(1, [(10**9, 0)])] if indexed else []
    source = tmp_path / "in.mcap"
    source.write_bytes(
        mcap_bytes(scan_schema(), scan_channel(), *_scan_chunk(10**9, indexed), broken, *index, *_scan_chunk(3 * 10**9))
    )
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 1, result.output
    assert "does not decompress" in result.stderr
    _no_internal_error(result)
    assert _filtered(output) == 6


@pytest.mark.parametrize("family", ["mcap", "rosbag1"])
def test_a_zero_filled_tail_is_recognised_at_once(tmp_path, chain, family):
    """The blocks a file system allocated before the recorder lost power: 64 MB of zeros (read nine bytes at
    a time as records before, which took minutes)."""
    if family == "mcap":
        data = mcap_bytes(scan_schema(), scan_channel(), *_scan_chunk(10**9), footer=False)
    else:
        scans = bag_connection(0, "/scan") + b"".join(bag_message(0, scan_payload("ros1"), 10**9 + k) for k in range(3))
        data = bag_bytes(bag_chunk(scans))
    source = tmp_path / f"in.{'mcap' if family == 'mcap' else 'bag'}"
    source.write_bytes(data + bytes(64 << 20))
    output = tmp_path / f"out.{source.suffix}"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain], timeout=60)
    assert code == 1, stderr
    assert f"ends in {64 << 20} zero bytes from byte {len(data)}" in stderr, stderr
    assert _filtered(output) == 3


# -- item 12: lying sizes and offsets ----------------------------------------------------------------------


def test_an_uncompressed_chunk_stating_two_to_the_63_bytes(tmp_path, chain, run_cli):
    records = [message(scan_payload(), 2 * 10**9)]
    content = records_bytes(*records)
    liar = Chunk(
        message_start_time=2 * 10**9,
        message_end_time=2 * 10**9,
        uncompressed_size=2**63,
        uncompressed_crc=0,
        compression="",
        data=content,
    )
    source = tmp_path / "in.mcap"
    source.write_bytes(mcap_bytes(scan_schema(), scan_channel(), *_scan_chunk(10**9), liar, *message_indexes(records)))
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 1 and "more than it can plausibly hold" in result.stderr, result.output
    _no_internal_error(result)
    assert _filtered(output) == 3


def test_a_message_index_offset_of_two_to_the_63(tmp_path, chain, run_cli):
    chunk, *_ = _scan_chunk(2 * 10**9)
    source = tmp_path / "in.mcap"
    source.write_bytes(
        mcap_bytes(scan_schema(), scan_channel(), *_scan_chunk(10**9), chunk, MessageIndex(1, [(2 * 10**9, 2**63)]))
    )
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 1 and "points past the end of its chunk" in result.stderr, result.output
    _no_internal_error(result)
    assert _filtered(output) == 3


def test_an_unknown_chunk_compression(tmp_path, chain, run_cli):
    chunk, *indexes = _scan_chunk(2 * 10**9)
    zipped = Chunk(
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        uncompressed_size=chunk.uncompressed_size,
        uncompressed_crc=chunk.uncompressed_crc,
        compression="zip",
        data=chunk.data,
    )
    source = tmp_path / "in.mcap"
    source.write_bytes(mcap_bytes(scan_schema(), scan_channel(), *_scan_chunk(10**9), zipped, *indexes))
    for command in (("filter", source, tmp_path / "out.mcap", "--chain", chain), ("info", source)):
        result = run_cli(*command)
        assert result.exit_code == 1 and "unknown compression 'zip'" in result.stderr, result.output
        _no_internal_error(result)
    assert _filtered(tmp_path / "out.mcap") == 3


def test_a_ros1_index_data_count_of_two_to_the_32_minus_1(tmp_path, chain, run_cli):
    scans = bag_connection(0, "/scan")
    entries = []
    for k in range(3):
        entries.append((10**9 + k, len(scans)))
        scans += bag_message(0, scan_payload("ros1"), 10**9 + k)
    first = bag_chunk(scans) + bag_index(0, entries)
    second = bag_chunk(scans) + bag_index(0, entries, count=2**32 - 1)
    third = bag_chunk(scans) + bag_index(0, entries)
    positions = [13 + 4096, 13 + 4096 + len(first), 13 + 4096 + len(first) + len(second)]
    index = bag_connection(0, "/scan") + b"".join(bag_chunk_info(p, {0: 3}) for p in positions)
    source = tmp_path / "in.bag"
    source.write_bytes(bag_bytes(first, second, third, index=index, conn_count=1, chunk_count=3))
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 1 and "states 4294967295 entries, more than the file holds" in result.stderr
    _no_internal_error(result)
    assert _filtered(output) >= 6


def test_one_scan_whose_intensities_count_says_two_to_the_31(tmp_path, chain, run_cli):
    """After 50 good scans: it is counted undecodable and copied, the others are filtered."""
    good = [message(scan_payload(), 10**9 + k) for k in range(50)]
    bad = bytearray(scan_payload())
    where = len(bad) - 4 * 30 - 4  # the intensities' length field, before 30 floats
    bad[where : where + 4] = struct.pack("<I", 2**31)
    records = [*good, message(bytes(bad), 10**9 + 50), message(scan_payload(), 10**9 + 51)]
    chunk, _ = chunk_of(records)
    source = tmp_path / "in.mcap"
    source.write_bytes(mcap_bytes(scan_schema(), scan_channel(), chunk, *message_indexes(records)))
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    _no_internal_error(result)
    import json

    topic = json.loads(result.stdout)["topics"][0]
    assert topic["scans_in"] == 52 and topic["scans_undecodable"] == 1 and topic["scans_out"] == 51
    assert bytes(bad) in {m.data for m in read_back(output) if m.topic == "/scan"}
