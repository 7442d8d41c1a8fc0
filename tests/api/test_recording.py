"""scanbatch.open: a recording's topics and its scans as batches, checked against rosbags' own reading."""

from __future__ import annotations

import os

import numpy as np
import pytest
from recordings import Scan, decode_scan, encoding_of, output_name, read_back, write_recording

import scanbatch

FORMATS = [("mcap", "cdr"), ("mcap", "ros1"), ("rosbag1", "lz4"), ("rosbag2", "sqlite3"), ("rosbag2", "mcap")]


def _scans(n: int = 12) -> list[Scan]:
    """Scans whose beam count changes twice, with intensities on some, stamps apart from their log times."""
    out = []
    for k in range(n):
        beams = 5 if k < 5 or k >= 9 else 7
        out.append(
            Scan(
                [0.5 + 0.1 * k + 0.01 * b for b in range(beams)],
                intensities=[float(100 * k + b) for b in range(beams)],
                angle_min=-0.5 - 0.001 * k,
                scan_time=0.025 + 0.0001 * k,
                sec=200 + k,
                nsec=1000 * k,
                frame_id="laser" if k % 3 else "lidar",
            )
        )
    return out


@pytest.mark.parametrize(("family", "detail"), FORMATS)
def test_scans_come_as_batches_of_one_beam_count_as_rosbags_reads_them(tmp_path, family, detail):
    scans = _scans()
    log_times = [(300 + k) * 10**9 + 7 for k in range(len(scans))]
    source = write_recording(tmp_path / output_name(family, "in"), family, detail, scans, log_times=log_times)
    with scanbatch.open(source) as rec:
        assert rec.format == family
        assert rec.topics["/scan"].count == len(scans) and rec.topics["/scan"].is_laserscan
        assert rec.topics["/scan"].encoding == encoding_of(family, detail)
        assert rec.scan_topics == ["/scan"]
        batches = list(rec.scans("/scan", batch_size=3))
    assert [len(b) for b in batches] == [3, 2, 3, 1, 3]  # a new beam count starts a batch; at most 3 each
    assert [b.beams for b in batches] == [5, 5, 7, 7, 5]
    joined_stamps = np.concatenate([b.stamps_ns for b in batches])
    assert joined_stamps.dtype == np.int64 and joined_stamps.tolist() == [s.sec * 10**9 + s.nsec for s in scans]
    logged = np.concatenate([b.log_times_ns for b in batches])
    assert logged.dtype == np.int64 and logged.tolist() == log_times
    stored = [m for m in read_back(source) if m.topic == "/scan"]
    rows = [(b, i) for b in batches for i in range(len(b))]
    for (batch, i), message in zip(rows, stored, strict=True):
        theirs = decode_scan(message.data, encoding_of(family, detail))
        assert batch.ranges.dtype == np.float32 and batch.intensities.dtype == np.float32
        assert batch.ranges[i].tolist() == theirs.ranges.tolist()
        assert batch.intensities[i].tolist() == theirs.intensities.tolist()
        for name in ("angle_min", "angle_increment", "time_increment", "scan_time", "range_min", "range_max"):
            assert getattr(batch, name)[i] == np.float32(getattr(theirs, name)), name
        assert batch.frame_id[i] == theirs.header.frame_id


def test_topics_without_a_summary_are_counted_in_one_pass(tmp_path):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    data = source.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: data.rindex(b"\x0f") - 100])  # no summary, no footer: read record by record
    with scanbatch.open(cut) as rec:
        counts = {name: topic.count for name, topic in rec.topics.items()}
        assert counts["/scan"] == 12
        assert sum(len(b) for b in rec.scans()) == 12


def test_the_scan_topic_must_be_there(tmp_path):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(3), more_scans={"/rear": _scans(2)})
    with scanbatch.open(source) as rec:
        with pytest.raises(scanbatch.ScanbatchError, match=r"name the scan topic \(LaserScan topics: /rear, /scan\)"):
            next(rec.scans())
        with pytest.raises(scanbatch.ScanbatchError, match=r"topic /scna is not in the recording; did you mean /scan"):
            next(rec.scans("/scna"))
        with pytest.raises(scanbatch.ScanbatchError, match=r"holds std_msgs/msg/String, not sensor_msgs/LaserScan"):
            next(rec.scans("/chatter"))
        assert sum(len(b) for b in rec.scans("/rear")) == 2
    with pytest.raises(scanbatch.ScanbatchError, match="closed"):
        next(rec.scans("/rear"))


def test_bad_inputs_are_the_command_lines_errors(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(scanbatch.UnreadableInputError) as err:
        scanbatch.open(empty)
    assert err.value.exit_code == 3
    with pytest.raises(scanbatch.ScanbatchError, match="no such file"):
        scanbatch.open(tmp_path / "missing.mcap")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(scanbatch.ScanbatchError, match="read only once"):
        scanbatch.open(fifo)


def test_a_damaged_chunk_is_a_note_or_with_strict_an_error(tmp_path):
    from mcap.reader import make_reader

    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(40), chunk_size=400)
    with source.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[3]
    data = bytearray(source.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 50] ^= 0xFF  # fails its CRC
    (tmp_path / "bad.mcap").write_bytes(data)
    with scanbatch.open(tmp_path / "bad.mcap") as rec:
        read = sum(len(b) for b in rec.scans("/scan"))
        assert 0 < read < 40 and rec.damage
    with scanbatch.open(tmp_path / "bad.mcap", strict=True) as rec, pytest.raises(scanbatch.RefusedDamageError):
        list(rec.scans("/scan"))


def test_import_scanbatch_loads_nothing_heavy():
    import subprocess
    import sys

    code = "import sys, scanbatch; scanbatch.ScanbatchError; print(sorted(m for m in sys.modules if m in HEAVY))"
    heavy = "{'numpy', 'scipy', 'yaml', 'mcap', 'rosbags', 'matplotlib', 'lz4', 'zstandard'}"
    done = subprocess.run([sys.executable, "-c", f"HEAVY = {heavy}; {code}"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def test_several_scan_topics_in_one_pass(tmp_path):
    rear = [Scan([2.0, 2.5], sec=100 + k, nsec=5) for k in range(7)]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(), more_scans={"/rear": rear})
    with scanbatch.open(source) as rec:
        assert sorted(rec.scan_topics) == ["/rear", "/scan"]
        got: dict[str, list[int]] = {}
        for topic, batch in rec.batches(batch_size=4):
            got.setdefault(topic, []).extend(batch.stamps_ns.tolist())
        assert got["/rear"] == [(100 + k) * 10**9 + 5 for k in range(7)]
        assert got["/scan"] == [s.sec * 10**9 + s.nsec for s in _scans()]
        assert [len(b) for _, b in rec.batches(["/rear"], batch_size=4)] == [4, 3]
