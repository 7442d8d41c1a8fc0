"""Damaged chunks and records: left out, resynced after, reported by info."""

from __future__ import annotations

import struct

from mcap.reader import make_reader
from range_cases import originals, simulated
from recordings import write_recording


def _mcap_with_small_chunks(path, scans):
    return write_recording(path, "mcap", "cdr", scans, chunk_size=8_000)


def test_a_damaged_mcap_chunk_is_left_out_so_the_output_opens(tmp_path, range_chain, run_cli):
    source = _mcap_with_small_chunks(tmp_path / "in.mcap", simulated(60))
    with source.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[3]
    data = bytearray(source.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 50] ^= 0xFF
    broken = tmp_path / "crc.mcap"
    broken.write_bytes(bytes(data))
    output = tmp_path / "out.mcap"
    result = run_cli("filter", broken, output, "--chain", range_chain)
    assert (result.exit_code == 1 and "left out" in result.stderr) or "could not be read" in result.stderr
    with output.open("rb") as stream:
        reader = make_reader(stream)
        messages = list(reader.iter_messages())  # every chunk that is there passes its CRC
        assert reader.get_summary().statistics.message_count == len(messages)
    kept = {(c.topic, m.log_time, m.data) for _, c, m in messages if not c.topic.endswith("_filtered")}
    assert kept <= set(originals(source)) and 0 < len(kept) < len(originals(source))


def test_a_damaged_lz4_chunk_no_longer_sinks_a_bag_output(tmp_path, range_chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "lz4", simulated(200, beams=400), chunk_size=60_000)
    data = bytearray(source.read_bytes())
    chunks = [i for i in range(len(data)) if data.startswith(b"compression=lz4", i)]
    target = chunks[len(chunks) // 2]
    data[target + 300 : target + 3300] = b"\xff" * 3000
    broken = tmp_path / "lz4bad.bag"
    broken.write_bytes(bytes(data))
    output = tmp_path / "out.bag"
    result = run_cli("filter", broken, output, "--chain", range_chain)
    assert result.exit_code == 1 and "does not decompress" in result.stderr
    assert output.exists()
    kept = set(originals(output))
    assert kept <= set(originals(source)) and len(kept) > len(originals(source)) // 3


def test_a_damaged_record_header_resyncs_at_the_next_indexed_chunk(tmp_path, range_chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", simulated(300, beams=300), chunk_size=60_000)
    from rosbags.rosbag1 import Reader

    with Reader(source) as reader:
        positions = [info.pos for info in reader.chunk_infos]
    assert len(positions) > 4
    data = bytearray(source.read_bytes())
    struct.pack_into("<I", data, positions[2], 0xFFFFFFF0)
    broken = tmp_path / "badrec.bag"
    broken.write_bytes(bytes(data))
    output = tmp_path / "out.bag"
    result = run_cli("filter", broken, output, "--chain", range_chain)
    assert result.exit_code == 1 and "skipped" in result.stderr
    kept = set(originals(output))
    assert kept <= set(originals(source)) and len(kept) > len(originals(source)) * 2 // 3


def test_info_reports_damage(tmp_path, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", simulated(60), chunk_size=8_000)
    data = source.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    result = run_cli("info", cut)
    assert result.exit_code == 1 and "cut off or damaged" in result.stderr
    assert "/scan:" in result.stdout
