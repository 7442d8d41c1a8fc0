"""Output compression (issue 13 item 15): --compression per family, copied chunks recompressed with their content
unchanged; ROS1 lz4 chunks as small as ROS1's own tools make them (each filtered scan beside its original)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
import yaml
from recordings import output_name, read_back, scans_from_batch, write_recording
from test_other_readers import SYSTEM_PYTHON

from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.3, upper_threshold: 5.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
"""
BOUNDS_CHAIN = """scan_filter_chain:
- {name: bounds, type: laser_filters/LaserScanAngularBoundsFilter, params: {lower_angle: -1.0, upper_angle: 1.0}}
"""
# What ROS1's own rosbag sees: each chunk's compression and, per topic, (time, chunk position, offset) entries.
ROSBAG_LAYOUT = """
import hashlib, json, sys, rosbag
bag = rosbag.Bag(sys.argv[1])
out = {"compressions": sorted({h.compression for h in bag._chunk_headers.values()}), "entries": {}, "sha": {}}
for conn, entries in bag._connection_indexes.items():
    topic = bag._connections[conn].topic
    out["entries"].setdefault(topic, []).extend([e.time.to_nsec(), e.chunk_pos, e.offset] for e in entries)
for topic, raw, t in bag.read_messages(raw=True):
    out["sha"].setdefault(topic, hashlib.sha256()).update(raw[1])
out["sha"] = {t: h.hexdigest() for t, h in out["sha"].items()}
print(json.dumps(out))
"""


@pytest.fixture
def chain(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _scans(n: int = 30):
    return scans_from_batch(simulate_scans(n, beams=360, fov=6.0, seed=8))


def _rosbag(path: Path) -> dict:
    """ROS1's own rosbag (Debian python3-rosbag) on a bag: it must read it, and says how it is laid out."""
    probe = subprocess.run([SYSTEM_PYTHON, "-c", "import rosbag, roslz4"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("Debian's python3-rosbag is not installed (.ci/run installs it with apt-get when run as root)")
    done = subprocess.run([SYSTEM_PYTHON, "-c", ROSBAG_LAYOUT, str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _same_messages(source: Path, output: Path) -> None:
    """Every message of ``source`` is in ``output`` unchanged, and output has its filtered twins besides."""
    before = sorted((m.topic, m.log_time, m.data) for m in read_back(source))
    after = sorted((m.topic, m.log_time, m.data) for m in read_back(output) if not m.topic.endswith("_filtered"))
    assert before == after
    filtered = [m for m in read_back(output) if m.topic == "/scan_filtered"]
    assert len(filtered) == len([m for m in read_back(source) if m.topic == "/scan"])


def _mcap_compressions(path: Path) -> set[str]:
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        return {c.compression for c in make_reader(stream).get_summary().chunk_indexes}


@pytest.mark.parametrize("wanted,stored", [("lz4", "lz4"), ("none", ""), ("zstd", "zstd")])
def test_mcap_compression_applies_to_copied_chunks_too(wanted, stored, tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(200), chunk_size=30_000)  # zstd chunks
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "-c", chain, "--compression", wanted, "-q")
    assert result.exit_code == 0, result.output
    assert _mcap_compressions(output) == {stored}
    _same_messages(source, output)


@pytest.mark.parametrize("wanted", ["bz2", "lz4", "none"])
def test_ros1_compression_applies_to_copied_chunks_too(wanted, tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none" if wanted != "none" else "bz2", _scans())
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "-c", chain, "--compression", wanted, "-q").exit_code == 0
    layout = _rosbag(output)
    assert layout["compressions"] == [wanted]
    _same_messages(source, output)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_ros2_zstd_as_each_storage_allows(storage, tmp_path, chain, run_cli):
    """mcap storage: zstd MCAP chunks (what rosbag2's mcap plugin and Foxglove read); sqlite3: per message."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(50))
    output = tmp_path / "out"
    result = run_cli("filter", source, output, "-c", chain, "--storage", storage, "--compression", "zstd", "-q")
    assert result.exit_code == 0, result.output
    meta = yaml.safe_load((output / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    words = json.loads(run_cli("info", output, "--json").stdout)["compression"]
    if storage == "mcap":
        assert meta["compression_mode"] == "" and _mcap_compressions(next(output.glob("*.mcap"))) == {"zstd"}
        assert words == "zstd chunks in its mcap storage"
    else:
        assert (meta["compression_mode"], meta["compression_format"]) == ("message", "zstd")
        assert words == "zstd (rosbag2 message compression)"
    _same_messages(source, output)


@pytest.mark.parametrize(
    "args,message",
    [
        (["out.mcap", "--compression", "bz2"], "--compression bz2: an MCAP file takes none, lz4, zstd"),
        (["out", "--compression", "lz4"], "--compression lz4: a ROS 2 bag takes none, zstd"),
        (["out.bag", "--compression", "zstd"], "--compression zstd: a ROS1 bag takes none, bz2, lz4"),
        (["out.mcap", "--storage", "sqlite3"], "--storage sqlite3 is for ROS 2 bag outputs"),
        (["out.bag", "--format", "mcap"], "out.bag is named like a ROS1 bag"),
    ],
)
def test_compression_and_storage_that_cannot_apply_are_refused(args, message, tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(5))
    result = run_cli("filter", source, *[str(tmp_path / a) if a.startswith("out") else a for a in args], "-c", chain)
    assert result.exit_code == 2 and message in result.stderr, result.stderr
    assert not list(tmp_path.glob("out*"))


# -- ROS1 lz4: filtered scans beside their originals ---------------------------------------------------------


def _pairs(layout: dict, raw: str = "/scan", filtered: str = "/scan_filtered") -> list[tuple[list, list]]:
    by_time = {}
    for t, pos, offset in layout["entries"][raw]:
        by_time.setdefault(t, []).append((pos, offset))
    return [(by_time[t][0], (pos, offset)) for t, pos, offset in layout["entries"][filtered]]


def test_ros1_lz4_puts_each_filtered_scan_right_after_its_original(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "lz4", _scans(200), chunk_size=200_000)
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "-c", chain, "-q").exit_code == 0
    layout = _rosbag(output)
    assert layout["compressions"] == ["lz4"]
    pairs = _pairs(layout)
    assert len(pairs) == 200
    for (raw_chunk, raw_offset), (chunk, offset) in pairs:
        assert chunk == raw_chunk and raw_offset < offset < raw_offset + 4000  # the next record (one scan)
    _same_messages(source, output)
    # what that buys: the filtered copy costs a fraction of its size (in a chunk of its own, all of it)
    assert output.stat().st_size < 1.35 * source.stat().st_size


def test_ros1_lz4_pairing_with_scans_the_chain_dropped(tmp_path, run_cli):
    """Every 4th scan has a NaN time_increment, which the angular bounds filter fails (the C++ throws): no output
    for those, the rest cut to fewer beams; the held chunks still go out whole, each twin beside its original."""
    scans = _scans(120)
    for scan in scans[::4]:
        scan.time_increment = math.nan
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", scans, chunk_size=100_000)
    chain = tmp_path / "bounds.yaml"
    chain.write_text(BOUNDS_CHAIN)
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, output, "-c", chain, "--compression", "lz4", "--json")
    assert result.exit_code == 0, result.output
    topic = json.loads(result.stdout)["topics"][0]
    assert (topic["scans_in"], topic["scans_out"], topic["scans_dropped"]) == (120, 90, 30)
    layout = _rosbag(output)
    assert layout["compressions"] == ["lz4"] and len(layout["entries"]["/scan_filtered"]) == 90
    for (raw_chunk, raw_offset), (chunk, offset) in _pairs(layout):
        assert chunk == raw_chunk and raw_offset < offset
    before = sorted((m.topic, m.log_time, m.data) for m in read_back(source))
    after = sorted((m.topic, m.log_time, m.data) for m in read_back(output) if m.topic != "/scan_filtered")
    assert before == after
    kept = {s.sec * 10**9 + s.nsec for k, s in enumerate(scans) if k % 4}
    assert {m.log_time for m in read_back(output) if m.topic == "/scan_filtered"} == kept


def test_ros1_pairing_over_its_memory_bound_writes_what_it_holds(tmp_path, chain, run_cli, monkeypatch):
    """A bound of 1 byte: every held chunk goes at once; the filtered scans then take chunks of their own."""
    import scanbatch.io.rosbag1.pairing as pairing

    monkeypatch.setattr(pairing, "HOLD", 1)
    source = write_recording(tmp_path / "in.bag", "rosbag1", "lz4", _scans(200), chunk_size=200_000)
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "-c", chain, "-q").exit_code == 0
    layout = _rosbag(output)
    assert len(_pairs(layout)) == 200
    _same_messages(source, output)


def test_bags_from_other_families_are_not_paired(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "ros1", _scans(20))
    output = tmp_path / output_name("rosbag1", "out")
    assert run_cli("filter", source, output, "-c", chain, "--compression", "lz4", "-q").exit_code == 0
    layout = _rosbag(output)
    assert layout["compressions"] == ["lz4"] and len(layout["entries"]["/scan_filtered"]) == 20


def test_ros1_message_records_read_at_once_match_record_by_record(tmp_path):
    """The vectorised read of a chunk's message headers (the layout every bag writer uses) gives what parsing
    each record gives, on bags of rosbags, of scanbatch and of ROS1's C++ recorder (the real bags)."""
    import numpy as np
    from conftest import REAL

    from scanbatch.io.rosbag1.format import message_records, read_u32, record_at, time_ns
    from scanbatch.io.rosbag1.reader import Rosbag1Reader

    written = write_recording(tmp_path / "in.bag", "rosbag1", "lz4", _scans(), chunk_size=20_000)
    bags = [written, *sorted(REAL.glob("*.bag"))]
    checked = 0
    for path in bags:
        with Rosbag1Reader(path) as reader:
            for record in reader.records():
                if not hasattr(record, "indexes"):
                    continue
                content = record.content()
                offsets = np.sort(np.concatenate([e["offset"] for e in record.indexes.values()]))
                columns = message_records(content, offsets)
                assert columns is not None, path
                for offset, conn, t, start, size in zip(offsets.tolist(), *(c.tolist() for c in columns)):
                    fields, data_start, data_size = record_at(content, offset)
                    assert (read_u32(fields["conn"]), time_ns(fields["time"]), data_start, data_size) == (
                        conn,
                        t,
                        start,
                        size,
                    )
                    checked += 1
    assert checked > 100
    # two records whose headers order their fields differently: read one by one instead
    from scanbatch.io.rosbag1.format import build_record, time_bytes, u32

    first = build_record({"op": b"\x02", "conn": u32(1), "time": time_bytes(5)}, b"abc")
    second = build_record({"conn": u32(1), "op": b"\x02", "time": time_bytes(6)}, b"de")
    assert message_records(first + second, np.array([0, len(first)])) is None
    assert message_records(first + first, np.array([0, len(first)])) is not None
    extra = build_record({"op": b"\x02", "conn": u32(1), "time": time_bytes(5), "x": b"1"}, b"abc")
    assert message_records(extra, np.array([0])) is None
