"""Compression bombs and oversized chunks (issue 12 item 5): reported as damage, skipped, memory bounded.

Every bomb is a few kilobytes that would expand to gigabytes. Each run is a child process whose
address space is capped (``hostile.run_limited``), so a regression fails here instead of taking the
machine: the cap is far below what any bomb expands to, and well above what scanbatch needs.
"""

from __future__ import annotations

import sqlite3

import pytest
from hostile import (
    GiB,
    bag_bytes,
    bag_chunk,
    bag_chunk_info,
    bag_connection,
    bag_index,
    bag_message,
    bomb_chunk,
    bz2_zeros,
    chunk_of,
    mcap_bytes,
    message,
    message_indexes,
    records_bytes,
    run_limited,
    scan_channel,
    scan_payload,
    scan_schema,
    zstd_zeros,
)
from mcap.records import Channel, MessageIndex
from recordings import ROS2_STORE, SCAN, Scan, read_back, serialize_scan

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
LIMIT_MB = 600  # the cap on each run's address space; every bomb below expands to more than 1 GiB


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _scan_chunk(t0: int):
    records = [message(scan_payload(), t0 + k) for k in range(3)]
    chunk, _ = chunk_of(records, start=t0, end=t0 + 2)
    return [chunk, *message_indexes(records)]


def _mcap_around(*bombs, footer: bool = True) -> bytes:
    """Honest scan chunks before and after the given records, and a second (non-scan) channel."""
    other = Channel(id=2, topic="/other", message_encoding="cdr", schema_id=1, metadata={})
    first, last = _scan_chunk(10**9), _scan_chunk(2 * 10**9)
    return mcap_bytes(scan_schema(), scan_channel(), other, *first, *last, *bombs, footer=footer)


def _filtered(output) -> list[int]:
    return [m.log_time for m in read_back(output) if m.topic == "/scan_filtered"]


def test_an_mcap_cut_off_inside_a_zstd_bomb_is_salvaged_within_bounds(tmp_path, chain):
    """The recovery path for a cut chunk decompressed everything there was: 7.6 GB from 122 KB. The whole
    records at the start of the cut chunk are still recovered."""
    whole_records = records_bytes(message(scan_payload(), 3 * 10**9))
    bomb = bomb_chunk(2 * GiB)
    bomb.data = zstd_zeros(2 * GiB, prefix=whole_records)
    source = tmp_path / "cut.mcap"
    source.write_bytes(_mcap_around(bomb, footer=False)[:-1000])
    for command in (["filter", source, tmp_path / "out.mcap", "--chain", chain], ["info", source]):
        code, stderr, _ = run_limited(command, LIMIT_MB)
        assert code == 1, stderr
        assert "cut off or damaged" in stderr and "1 whole records were recovered" in stderr, stderr
    assert len(_filtered(tmp_path / "out.mcap")) == 7


@pytest.mark.parametrize("channel", [1, 2], ids=["scan chunk", "copied chunk"])
def test_zstd_chunks_stating_a_large_size_are_refused(tmp_path, chain, channel):
    """1.37 GB stated (and true) was within the old allowance; six of them took 2.7 GB. A chunk of scans is
    read on the main thread, a chunk of another topic checked on the writer's thread while it is copied:
    both are left out and reported, and the output opens."""
    bomb = [bomb_chunk(int(1.37e9)), MessageIndex(channel, [(10**9, 0)])]
    source = tmp_path / "bombs.mcap"
    source.write_bytes(_mcap_around(*bomb * 6))
    output = tmp_path / "out.mcap"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert stderr.count("more than it can plausibly hold") == 6, stderr
    assert "writing the output failed" not in stderr and "internal error" not in stderr
    assert len(_filtered(output)) == 6
    assert {m.topic for m in read_back(output)} == {"/scan", "/scan_filtered"}


def test_a_zstd_chunk_within_the_plausible_ratio_is_bounded_by_max_chunk_size(tmp_path, chain):
    """A chunk whose stated size the ratio allows (1 GiB floor) still cannot pass --max-chunk-size; raising
    --max-chunk-size reads it."""
    records = [message(scan_payload(beams=100_000), 10**9 + 5)]
    chunk, _ = chunk_of(records)
    source = tmp_path / "big.mcap"
    source.write_bytes(_mcap_around(chunk, *message_indexes(records)))
    output = tmp_path / "out.mcap"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain, "--max-chunk-size", "256K"], LIMIT_MB)
    assert code == 1 and "more than --max-chunk-size 256K (raise --max-chunk-size to read it)" in stderr, stderr
    assert len(_filtered(output)) == 6
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain, "--force", "--max-chunk-size", "1M"])
    assert code == 0, stderr
    assert len(_filtered(output)) == 7


def test_an_lz4_chunk_decompressing_past_its_stated_size(tmp_path, chain):
    """3.7 MB stating a small size expanded to 1.75 GB, exit 0."""
    source = tmp_path / "lz4.mcap"
    source.write_bytes(_mcap_around(bomb_chunk(2 * GiB, "lz4", stated=1000), MessageIndex(1, [(10**9, 0)])))
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out.mcap", "--chain", chain], LIMIT_MB)
    assert code == 1 and "decompresses to more than the 1000 bytes it states" in stderr, stderr
    assert len(_filtered(tmp_path / "out.mcap")) == 6


def test_an_oversized_chunk_record_is_skipped_unread(tmp_path, chain):
    """A chunk record larger than --max-chunk-size is passed over (not read into memory) and reading goes on."""
    records = [message(scan_payload(beams=100_000), 10**9 + 5)]
    chunk, _ = chunk_of(records, compression="")
    source = tmp_path / "big.mcap"
    source.write_bytes(_mcap_around(chunk, *message_indexes(records)))
    output = tmp_path / "out.mcap"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain, "--max-chunk-size", "64K"], LIMIT_MB)
    assert code == 1 and "is larger than --max-chunk-size 64K" in stderr, stderr
    assert len(_filtered(output)) == 6


def _bag_scans(first_conn: int = 0) -> tuple[bytes, list[tuple[int, int]]]:
    """Chunk content with a scan connection and three scans, and their (time, offset) index entries."""
    content = bag_connection(first_conn, "/scan")
    entries = []
    for k in range(3):
        entries.append((10**9 + k, len(content)))
        content += bag_message(first_conn, scan_payload("ros1"), 10**9 + k)
    return content, entries


def test_an_unindexed_bag_with_a_bz2_bomb(tmp_path, chain):
    """6.6 KB -> 5.7 GB: the bomb is reported and the chunks around it are read."""
    scans, _ = _bag_scans()
    other = bag_connection(1, "/other", "std_msgs/String")
    source = tmp_path / "bomb.bag"
    source.write_bytes(
        bag_bytes(
            bag_chunk(scans, "bz2"), bag_chunk(other, "bz2", data=bz2_zeros(2 * GiB), size=len(other)), bag_chunk(scans)
        )
    )
    output = tmp_path / "out.bag"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert f"decompresses to more than the {len(other)} bytes it states" in stderr, stderr
    assert "internal error" not in stderr
    assert len(_filtered(output)) == 6


def test_an_indexed_bag_with_a_bomb_in_a_chunk_that_is_only_copied(tmp_path, chain):
    """8 KB -> 5.7 GB on the writer's thread, blamed on the output: now left out as damage of the input."""
    scans, entries = _bag_scans()
    string = bag_connection(1, "/other", "std_msgs/String")
    bomb_content = string + bag_message(1, b"\x02\x00\x00\x00hi")
    chunks = [
        bag_chunk(scans) + bag_index(0, entries),
        bag_chunk(bomb_content, "bz2", data=bz2_zeros(2 * GiB), size=len(bomb_content))
        + bag_index(1, [(10**9, len(string))]),
    ]
    position = 13 + 4096
    infos = []
    for chunk, counts in zip(chunks, [{0: 3}, {1: 1}], strict=True):
        infos.append(bag_chunk_info(position, counts))
        position += len(chunk)
    index = bag_connection(0, "/scan") + bag_connection(1, "/other", "std_msgs/String") + b"".join(infos)
    source = tmp_path / "bomb.bag"
    source.write_bytes(bag_bytes(*chunks, index=index, conn_count=2, chunk_count=2))
    output = tmp_path / "out.bag"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert "left out of the output" in stderr and "writing the output failed" not in stderr, stderr
    assert len(_filtered(output)) == 3


def _ros2_bag(path, mode: str | None):
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    writer = Writer(path, version=8)
    if mode:
        writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    writer.open()
    connection = writer.add_connection("/scan", SCAN, typestore=ROS2_STORE)
    for k in range(4):
        writer.write(connection, 10**9 + k, serialize_scan(Scan(ranges=[1.0 + k] * 30), "cdr"))
    writer.close()
    return path


@pytest.mark.parametrize("mode", ["message", "file"])
def test_compressed_ros2_bags_are_read_and_written_alike(tmp_path, chain, mode, run_cli):
    source = _ros2_bag(tmp_path / "bag", mode)
    output = tmp_path / "out"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert [m.data for m in read_back(output) if m.topic == "/scan"] == [m.data for m in read_back(source)]
    assert len(_filtered(output)) == 4
    assert f"compression_mode: {mode}" in (output / "metadata.yaml").read_text().lower()


def test_a_ros2_message_bomb_is_left_out_and_the_other_messages_kept(tmp_path, chain):
    """128 KB of per-message zstd expanded to 5.8 GB, exit 0."""
    source = _ros2_bag(tmp_path / "bag", "message")
    with sqlite3.connect(next(source.glob("*.db3"))) as db:
        db.execute("UPDATE messages SET data = ? WHERE id = 2", (zstd_zeros(2 * GiB),))
    db.close()
    output = tmp_path / "out"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert "1 messages on /scan do not decompress within their allowance" in stderr, stderr
    assert len(_filtered(output)) == 3


def test_a_ros2_file_bomb_is_refused(tmp_path, chain):
    """Per-file compression was decompressed to a temporary folder without a bound (a disk bomb)."""
    source = _ros2_bag(tmp_path / "bag", "file")
    next(source.glob("*.zstd")).write_bytes(zstd_zeros(2 * GiB))
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out", "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert "can plausibly hold" in stderr and stderr.count("\n") == 1, stderr
    assert not (tmp_path / "out").exists()


def test_an_oversized_bag_chunk_is_skipped_unread_with_its_index(tmp_path, chain):
    """ROS1 likewise: the chunk is passed over by a seek, and so is its index data."""
    scans, entries = _bag_scans()
    big = bag_connection(1, "/big", "std_msgs/String")
    big_entries = [(10**9, len(big))]
    big += bag_message(1, b"\x00\x00\x10\x00" + b"x" * (1 << 20))  # a 1 MiB string
    chunks = [bag_chunk(scans) + bag_index(0, entries), bag_chunk(big) + bag_index(1, big_entries), bag_chunk(scans)]
    source = tmp_path / "big.bag"
    source.write_bytes(bag_bytes(*chunks))
    output = tmp_path / "out.bag"
    code, stderr, _ = run_limited(["filter", source, output, "--chain", chain, "--max-chunk-size", "64K"], LIMIT_MB)
    assert code == 1 and "is larger than --max-chunk-size 64K" in stderr, stderr
    assert len(_filtered(output)) == 6
    assert {m.topic for m in read_back(output)} == {"/scan", "/scan_filtered"}


def test_a_bomb_in_a_ros2_bags_mcap_storage(tmp_path, chain):
    """The storage files of a ROS 2 bag in mcap storage are read by the same bounded reader."""
    from recordings import scans_from_batch, write_recording

    from scanbatch.simulate import simulate_scans

    source = write_recording(tmp_path / "bag", "rosbag2", "mcap", scans_from_batch(simulate_scans(3, beams=30)))
    storage = next(source.glob("*.mcap"))
    storage.write_bytes(_mcap_around(bomb_chunk(int(1.37e9)), MessageIndex(1, [(10**9, 0)])))
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out", "--chain", chain], LIMIT_MB)
    assert code == 1, stderr
    assert "more than it can plausibly hold" in stderr and "internal error" not in stderr, stderr
