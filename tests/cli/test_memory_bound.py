"""Honest recordings that used to take gigabytes (issue 12 item 7): huge scans, a thousand topics, a widening
chain. Each run's address space is capped far below what the old batching needed, so a regression fails."""

from __future__ import annotations

import zlib

import zstandard
from hostile import (
    MCAP_MAGIC,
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
from mcap.records import Channel, Chunk, DataEnd, Footer, Message
from recordings import read_back

LIMIT_MB = 600


def _chain(tmp_path, text: str):
    chain = tmp_path / "chain.yaml"
    chain.write_text(f"scan_filter_chain:\n- {text}\n")
    return chain


def _filtered(output) -> int:
    return sum(m.topic.endswith("_filtered") for m in read_back(output))


def _repeated(tmp_path, channels: list[Channel], chunk_records: list, copies: int):
    """An MCAP of one chunk's records repeated ``copies`` times (compressed once)."""
    content = records_bytes(*chunk_records)
    chunk = Chunk(
        message_start_time=10**9,
        message_end_time=10**9,
        uncompressed_size=len(content),
        uncompressed_crc=zlib.crc32(content),
        compression="zstd",
        data=zstandard.ZstdCompressor(level=1).compress(content),
    )
    body = records_bytes(chunk, *message_indexes(chunk_records)) * copies
    source = tmp_path / "in.mcap"
    head = mcap_bytes(scan_schema(), *channels, footer=False)
    source.write_bytes(head + body + records_bytes(DataEnd(0), Footer(0, 0, 0)) + MCAP_MAGIC)
    return source


def test_scans_of_a_million_beams_go_a_few_at_a_time(tmp_path):
    """300 scans of 1M beams (189 KB) peaked at 5.9 GB: a batch of 256 of them at once."""
    payload = scan_payload(beams=1_000_000)
    source = _repeated(tmp_path, [scan_channel()], [message(payload, 10**9)], 40)
    chain = _chain(tmp_path, "{name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}")
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out.mcap", "--chain", chain, "-q"], LIMIT_MB)
    assert code == 0, stderr
    assert _filtered(tmp_path / "out.mcap") == 40


def test_a_thousand_topics_do_not_each_hold_a_full_batch(tmp_path):
    """1000 topics x 1081 beams took 1.25 GB: every topic's batch filling up at once."""
    ids = range(1, 1001)
    channels = [scan_channel(k, f"/scan{k}") for k in ids]
    payload = scan_payload(beams=2000)
    records = [Message(channel_id=k, sequence=0, log_time=10**9, publish_time=10**9, data=payload) for k in ids]
    source = _repeated(tmp_path, channels, records, 40)  # 40 scans per topic: 640 MB of payloads in a few MB
    chain = _chain(tmp_path, "{name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}")
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out.mcap", "--chain", chain, "-q"], LIMIT_MB, 300)
    assert code == 0, stderr
    assert _filtered(tmp_path / "out.mcap") == 40_000


def test_a_chain_that_widens_scans_shrinks_its_batches(tmp_path):
    """LaserScanBinningFilter num_bins 3e6 on the example took 11.7 GB; a million bins now go a scan at a time."""
    records = [message(scan_payload(beams=720), 10**9 + k) for k in range(200)]
    chunk, _ = chunk_of(records)
    source = tmp_path / "in.mcap"
    source.write_bytes(mcap_bytes(scan_schema(), scan_channel(), chunk, *message_indexes(records)))
    chain = _chain(tmp_path, "{name: b, type: laser_filters/LaserScanBinningFilter, params: {num_bins: 1000000}}")
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out.mcap", "--chain", chain, "-q"], LIMIT_MB)
    assert code == 0, stderr
    assert _filtered(tmp_path / "out.mcap") == 200


def test_a_temporal_window_larger_than_the_bound_is_refused_when_its_scans_show_their_size(tmp_path, run_cli):
    records = [message(scan_payload(beams=100_000), 10**9 + k) for k in range(3)]
    chunk, _ = chunk_of(records)
    source = tmp_path / "in.mcap"
    source.write_bytes(mcap_bytes(scan_schema(), scan_channel(), chunk, *message_indexes(records)))
    chain = _chain(
        tmp_path,
        "{name: m, type: laser_filters/LaserMedianFilter, params: {internal_filter: [{name: w, type: "
        "filters/MultiChannelMedianFilterFloat, params: {number_of_observations: 1000}}]}}",
    )
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 2, result.output
    assert "holds more than 64 MB (the memory bound); lower number_of_observations" in result.stderr
    assert not (tmp_path / "out.mcap").exists()
