"""Damaged, truncated and unusual recordings: what can be read is read, nothing is altered, never a traceback."""

from __future__ import annotations

import hashlib
import json
import shutil
import sqlite3
import struct

import pytest
from conftest import DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _scans(n=60, beams=200):
    return scans_from_batch(simulate_scans(n, beams=beams, seed=5))


def _digest(path):
    if path.is_dir():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(path.iterdir())}
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _clean_failure(result, output, tmp_path):
    """No traceback, one-line error lines on stderr, no output and no temporary file left."""
    assert "Traceback" not in result.output
    assert all(line.startswith("scanbatch: ") for line in result.stderr.splitlines())
    assert not output.exists()
    assert not [p for p in tmp_path.iterdir() if ".scanbatch-" in p.name]


def _subset_of(output, source) -> int:
    """Every original message in ``output`` is one of ``source``'s, byte for byte; returns how many."""
    originals = {(m.topic, m.log_time, m.data) for m in read_back(source)}
    kept = [(m.topic, m.log_time, m.data) for m in read_back(output) if not m.topic.endswith("_filtered")]
    assert set(kept) <= originals
    return len(kept)


def test_mcap_without_summary_or_index_is_read_as_a_stream(tmp_path, chain, run_cli):
    from mcap.writer import IndexType, Writer
    from recordings import ROS2_STORE, SCAN, _scan_message

    source = tmp_path / "bare.mcap"
    scans = _scans(30)
    with source.open("wb") as stream:
        writer = Writer(
            stream,
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
        )
        writer.start("ros2", "tests")
        schema = writer.register_schema(SCAN, "ros2msg", ROS2_STORE.generate_msgdef(SCAN, ros_version=2)[0].encode())
        channel = writer.register_channel("/scan", "cdr", schema)
        for i, scan in enumerate(scans):
            data = bytes(ROS2_STORE.serialize_cdr(_scan_message(scan, ROS2_STORE), SCAN))
            writer.add_message(channel, 10**9 + i, data, 10**9 + i)
        writer.finish()
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    assert len([m for m in read_back(output) if m.topic == "/scan_filtered"]) == 30
    assert _subset_of(output, source) == 30


def test_cut_off_mcap_keeps_every_whole_message(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(80), chunk_size=20_000)
    cut = tmp_path / "cut.mcap"
    data = source.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    output = tmp_path / "out.mcap"
    result = run_cli("filter", cut, output, "--chain", chain)
    assert result.exit_code == 1
    assert "cut off or damaged after byte" in result.stderr
    assert 20 < _subset_of(output, source) < len(read_back(source))
    strict = run_cli("filter", cut, tmp_path / "strict.mcap", "--chain", chain, "--strict")
    assert strict.exit_code == 1 and "--strict" in strict.stderr
    _clean_failure(strict, tmp_path / "strict.mcap", tmp_path)


FORMATS = [("mcap", "cdr", "in.mcap"), ("rosbag1", "lz4", "in.bag"), ("rosbag1", "none", "in.bag")]


@pytest.mark.parametrize("family,detail,name", FORMATS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fraction=st.floats(0.0, 1.0), flips=st.lists(st.integers(0, 10**7), max_size=3))
def test_truncated_or_corrupted_inputs_never_crash(family, detail, name, fraction, flips, tmp_path_factory, run_cli):
    """Cut every format at any offset, flip bytes anywhere: exit 0, 1 or 2 with a message, input untouched."""
    tmp_path = tmp_path_factory.mktemp("fuzz")
    source = write_recording(tmp_path / name, family, detail, _scans(20, 50))
    pristine = source.read_bytes()
    damaged = bytearray(pristine[: int(len(pristine) * fraction)])
    for flip in flips:
        if damaged:
            damaged[flip % len(damaged)] ^= 0xFF
    broken = tmp_path / ("broken" + source.suffix)
    broken.write_bytes(bytes(damaged))
    before = _digest(broken)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    output = tmp_path / ("out" + source.suffix)
    result = run_cli("filter", broken, output, "--chain", chain)
    assert result.exit_code in (0, 1, 2, 3), result.output
    assert "Traceback" not in result.output and "internal error" not in result.stderr, result.stderr
    assert _digest(broken) == before
    if result.exit_code in (2, 3) or not output.exists():
        assert result.stderr.strip()
        _clean_failure(result, output, tmp_path)
    elif not flips:
        _subset_of(output, source)  # a cut file: what was kept is exactly the original


def test_unindexed_rosbag1_is_read_chunk_by_chunk(tmp_path, chain, run_cli):
    """A .bag.active left behind: no index section, index_pos 0 in the bag header."""
    source = write_recording(tmp_path / "in.bag", "rosbag1", "bz2", _scans(40))
    data = bytearray(source.read_bytes())
    index_pos = data.index(b"index_pos=") + len(b"index_pos=")
    (position,) = struct.unpack_from("<Q", data, index_pos)
    data[index_pos : index_pos + 8] = bytes(8)
    active = tmp_path / "in.bag.active"
    active.write_bytes(bytes(data[:position]))
    output = tmp_path / "out.bag"
    result = run_cli("filter", active, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "not indexed" in result.stderr
    assert _subset_of(output, source) == len(read_back(source))
    assert len([m for m in read_back(output) if m.topic == "/scan_filtered"]) == 40


def test_rosbag1_with_a_corrupt_chunk(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "bz2", _scans(40))
    data = bytearray(source.read_bytes())
    chunk = data.index(b"compression=bz2")
    for k in range(200, 260):
        data[chunk + k] ^= 0x5A
    broken = tmp_path / "broken.bag"
    broken.write_bytes(bytes(data))
    output = tmp_path / "out.bag"
    result = run_cli("filter", broken, output, "--chain", chain)
    assert result.exit_code == 1
    assert "bz2 chunk does not decompress" in result.stderr
    assert "Traceback" not in result.output


def test_real_bag_with_a_misstated_index_is_read_whole(tmp_path, chain, run_cli):
    """scan_tools' 2010 Hokuyo bag, which rosbags refuses: its IndexData states 5560 bytes for 278 entries."""
    source = DATA / "real" / "scan_tools_laser_scan_matcher_demo.bag"
    output = tmp_path / "demo.bag"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    warnings = json.loads(result.stdout)["warnings"]  # with --json the warnings are inside the document
    assert any("states 5560 bytes for 278 entries" in w and "rosbag reindex" in w for w in warnings), warnings
    assert result.stderr == ""
    scans = [m for m in read_back(output) if m.topic == "/scan"]
    assert len(scans) == 360 == len([m for m in read_back(output) if m.topic == "/scan_filtered"])
    strict = run_cli("filter", source, tmp_path / "strict.bag", "--chain", chain, "--strict")
    assert strict.exit_code == 1 and "refused: --strict" in strict.stderr
    assert not (tmp_path / "strict.bag").exists()


def test_ros2_bag_without_or_with_wrong_metadata(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans(10))
    originals = len(read_back(source))
    (source / "metadata.yaml").rename(tmp_path / "metadata.yaml")
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    assert "ros2 bag reindex" in result.stderr
    assert len([m for m in read_back(output) if m.topic != "/scan_filtered"]) == originals
    wrong = (tmp_path / "metadata.yaml").read_text().replace("bag.db3", "elsewhere.db3")
    (source / "metadata.yaml").write_text(wrong)
    result = run_cli("filter", source, tmp_path / "out2.mcap", "--chain", chain)
    assert result.exit_code == 0 and "missing" in result.stderr
    (source / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    assert run_cli("filter", source, tmp_path / "out3.mcap", "--chain", chain).exit_code == 0


def test_ros2_bag_with_a_truncated_database(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans(200))
    db3 = next(source.glob("*.db3"))
    db3.write_bytes(db3.read_bytes()[: db3.stat().st_size // 2])
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code in (1, 2), result.output
    assert "SQLite database is damaged" in result.stderr or "could not be read" in result.stderr
    assert "Traceback" not in result.output


def test_locked_database_is_still_read(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans(10))
    db3 = next(source.glob("*.db3"))
    holder = sqlite3.connect(db3)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    finally:
        holder.rollback()
        holder.close()
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        assert "locked" in result.stderr


def test_directory_with_no_bag_and_a_dangling_path(tmp_path, chain, run_cli):
    empty = tmp_path / "nothing"
    empty.mkdir()
    result = run_cli("filter", empty, tmp_path / "o.mcap", "--chain", chain)
    assert result.exit_code == 3 and "not a ROS 2 bag" in result.stderr
    link = tmp_path / "dangling.mcap"
    link.symlink_to(tmp_path / "gone.mcap")
    result = run_cli("filter", link, tmp_path / "o.mcap", "--chain", chain)
    assert result.exit_code == 2 and "no such file" in result.stderr


def test_many_topics_and_large_messages_come_out_identical(tmp_path, chain, run_cli):
    """Images, point clouds, latched topics and a 6 MB message survive every format unchanged."""
    from recordings import ROS1_STORE, ROS2_STORE

    for family, detail, name in (
        ("mcap", "cdr", "big.mcap"),
        ("rosbag1", "lz4", "big.bag"),
        ("rosbag2", "mcap", "bigdir"),
    ):
        store = ROS1_STORE if family == "rosbag1" else ROS2_STORE
        T = store.types
        extra = {"seq": 0} if family == "rosbag1" else {}
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=0), frame_id="cam", **extra
        )
        import numpy as np

        image = T["sensor_msgs/msg/Image"](
            header=header,
            height=1024,
            width=2048,
            encoding="rgb8",
            is_bigendian=0,
            step=6144,
            data=np.random.default_rng(1).integers(0, 255, 6291456, np.uint8),
        )
        cloud = T["sensor_msgs/msg/PointCloud2"](
            header=header,
            height=1,
            width=3,
            fields=[],
            is_bigendian=False,
            point_step=12,
            row_step=36,
            data=np.arange(36, dtype=np.uint8),
            is_dense=True,
        )
        source = tmp_path / name
        write_recording(
            source,
            family,
            detail,
            _scans(5),
            extra_messages=[
                ("/camera/image", "sensor_msgs/msg/Image", 10**9 + 3, image),
                ("/points", "sensor_msgs/msg/PointCloud2", 10**9 + 4, cloud),
            ],
        )
        output = tmp_path / f"out_{name}"
        assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
        assert _subset_of(output, source) == len(read_back(source))
        assert max(len(m.data) for m in read_back(output)) > 6_000_000


@pytest.mark.parametrize(
    "family,detail,name",
    [
        ("mcap", "cdr", "in.mcap"),
        ("rosbag1", "lz4", "in.bag"),
        ("rosbag2", "sqlite3", "indir"),
        ("rosbag2", "mcap", "indir2"),
    ],
)
def test_output_is_deterministic(family, detail, name, tmp_path, chain, run_cli):
    """The same input and chain give byte-identical output (written twice to the same name)."""
    source = write_recording(tmp_path / name, family, detail, _scans(30))
    output = tmp_path / f"out{'' if family == 'rosbag2' else source.suffix}"
    outputs = []
    for _ in range(2):
        assert run_cli("filter", source, output, "--chain", chain, "-q", "--force").exit_code == 0
        outputs.append(_digest(output))
    assert outputs[0] == outputs[1]


def test_input_is_never_modified(tmp_path, chain, run_cli):
    for family, detail, name in (("mcap", "cdr", "a.mcap"), ("rosbag1", "bz2", "a.bag"), ("rosbag2", "sqlite3", "a")):
        source = write_recording(tmp_path / name, family, detail, _scans(10))
        before = _digest(source)
        run_cli(
            "filter",
            source,
            tmp_path / f"o_{name}{'.mcap' if family == 'rosbag2' else ''}",
            "--chain",
            chain,
            "--replace",
            "-q",
        )
        assert _digest(source) == before
    shutil.rmtree(tmp_path / "a")
