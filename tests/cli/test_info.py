"""`scanbatch info` (issue 13 item 20): counts and times from the recording's summary, only each scan topic's
first message read, several INPUTs, compression words; checked against the full pass and the written scans."""

from __future__ import annotations

import json

import pytest
from recordings import output_name, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

KINDS = [("mcap", "cdr"), ("mcap", "ros1"), ("rosbag1", "lz4"), ("rosbag1", "none"), ("rosbag2", "sqlite3"),
         ("rosbag2", "mcap")]  # fmt: skip


def _scans(n: int = 120):
    return scans_from_batch(simulate_scans(n, beams=90, fov=4.0, rate=25.0, frame_id="lidar_front", seed=3))


def _info(run_cli, *args) -> dict:
    result = run_cli("info", *args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.mark.parametrize("family,detail", KINDS, ids=[f"{f}-{d}" for f, d in KINDS])
def test_the_summary_gives_what_reading_every_message_gives(family, detail, tmp_path, run_cli):
    scans = _scans()
    source = write_recording(tmp_path / output_name(family, "in"), family, detail, scans, chunk_size=20_000)
    quick, full = _info(run_cli, source), _info(run_cli, source, "--full")
    assert quick["read"] == "summary" and full["read"] == "every message"
    for key in ("format", "storage", "compression", "messages", "start_ns", "end_ns", "size_bytes"):
        assert quick[key] == full[key], key
    for fast, slow in zip(quick["topics"], full["topics"], strict=True):
        for key in ("topic", "type", "encoding", "messages", "first_ns", "last_ns", "rate_hz", "first_scan"):
            assert fast[key] == slow[key], (fast["topic"], key)
    scan = next(t for t in quick["topics"] if t["topic"] == "/scan")
    first = scans[0]
    assert scan["first_scan"] == pytest.approx(
        {
            "frame_id": "lidar_front",
            "beams": 90,
            "angle_min": first.angle_min,
            "angle_max": first.angle_max,
            "angle_increment": first.angle_increment,
            "range_min": first.range_min,
            "range_max": first.range_max,
            "intensities": 90,
        }
    )
    assert scan["rate_hz"] == pytest.approx(25.0) and scan["messages"] == len(scans)
    assert scan["first_ns"] == first.sec * 10**9 + first.nsec


def test_compression_is_named_for_every_family(tmp_path, run_cli):
    cases = {
        ("mcap", "cdr"): "zstd chunks",  # as tests/recordings.py writes MCAP
        ("rosbag1", "lz4"): "lz4 chunks",
        ("rosbag1", "bz2"): "bz2 chunks",
        ("rosbag1", "none"): "uncompressed",
        ("rosbag2", "sqlite3"): "uncompressed",
    }
    for (family, detail), words in cases.items():
        source = write_recording(tmp_path / output_name(family, f"in{detail}"), family, detail, _scans(5))
        assert _info(run_cli, source)["compression"] == words
        assert f", {words}," in run_cli("info", source).stdout


def test_only_what_the_summary_lacks_is_read(tmp_path, run_cli):
    """A chunk in the middle that does not decompress: the summary still answers (nothing read there); the full
    pass finds the damage. So the default reads the first chunks of the scan topic, not the whole file."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(400), chunk_size=20_000)
    from mcap.reader import make_reader

    with source.open("rb") as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    middle = chunks[len(chunks) // 2]
    data = bytearray(source.read_bytes())
    start = middle.chunk_start_offset + middle.chunk_length - middle.compressed_size
    data[start : start + middle.compressed_size] = b"\xff" * middle.compressed_size
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    quick = run_cli("info", broken, "--json")
    assert quick.exit_code == 0 and json.loads(quick.stdout)["messages"] == _info(run_cli, source)["messages"]
    full = run_cli("info", broken, "--full")
    assert full.exit_code == 1 and "MCAP chunk does not decompress" in full.stderr


def test_several_inputs_one_unreadable(tmp_path, run_cli):
    good = write_recording(tmp_path / "a.bag", "rosbag1", "none", _scans(5))
    other = write_recording(tmp_path / "b.mcap", "mcap", "cdr", _scans(7))
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a recording at all")
    text = run_cli("info", good, junk, other)
    assert text.exit_code == 3  # the worst of the INPUTs: not a recording
    assert f"{good}: rosbag1" in text.stdout and f"{other}: mcap" in text.stdout
    assert text.stderr.count("scanbatch: error:") == 1 and "junk.bag" in text.stderr
    documents = json.loads(run_cli("info", good, junk, other, "--json").stdout)
    assert [d["path"] for d in documents] == [str(good), str(junk), str(other)]
    assert documents[1]["exit_code"] == 3 and "not an MCAP file" in documents[1]["error"]
    assert [t["messages"] for t in documents[2]["topics"] if t["topic"] == "/scan"] == [7]


def test_a_stream_is_read_message_by_message(tmp_path, run_cli):
    import subprocess
    import sys

    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(10))
    done = subprocess.run(
        [sys.executable, "-m", "scanbatch", "info", "-", "--json"], stdin=source.open("rb"), capture_output=True
    )
    assert done.returncode == 0, done.stderr
    streamed = json.loads(done.stdout)
    assert streamed["read"] == "every message" and streamed["messages"] == _info(run_cli, source)["messages"]
