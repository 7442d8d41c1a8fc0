"""`scanbatch filter` end to end on every recording family: originals untouched, filtered scans right."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA
from recordings import (
    FORMATS,
    Scan,
    decode_scan,
    encoding_of,
    output_name,
    read_back,
    scans_from_batch,
    write_recording,
)

from scanbatch.simulate import simulate_scans

RANGE_CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 4.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
"""


def expected_range(ranges: np.ndarray) -> np.ndarray:
    """The range filter above, written independently: <= 0.5 -> NaN, else >= 4.0 -> inf."""
    out = []
    for r in ranges.astype(float):
        out.append(math.nan if r <= 0.5 else math.inf if r >= 4.0 else r)
    return np.array(out, np.float32)


@pytest.fixture
def chain(tmp_path) -> Path:
    path = tmp_path / "range.yaml"
    path.write_text(RANGE_CHAIN)
    return path


def _scans(n: int = 30, beams: int = 90) -> list[Scan]:
    return scans_from_batch(simulate_scans(n, beams=beams, fov=4.7, seed=1))


def _originals_identical(source: Path, output: Path, filtered_topic: str = "/scan_filtered") -> None:
    """Every message of ``source`` is in ``output`` with the same topic, log time and bytes (and no more)."""
    before = sorted((m.topic, m.log_time, m.data) for m in read_back(source))
    after = sorted((m.topic, m.log_time, m.data) for m in read_back(output) if m.topic != filtered_topic)
    assert before == after


@pytest.mark.parametrize("family,detail", FORMATS, ids=[f"{f}-{d}" for f, d in FORMATS])
def test_filter_every_format(family, detail, tmp_path, chain, run_cli):
    scans = _scans()
    source = write_recording(tmp_path / output_name(family, "in"), family, detail, scans)
    output = tmp_path / output_name(family, "out")
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["topics"][0]["scans_in"] == summary["topics"][0]["scans_out"] == len(scans)

    _originals_identical(source, output)
    stored = sorted((m for m in read_back(output) if m.topic == "/scan_filtered"), key=lambda m: m.log_time)
    originals = sorted((m for m in read_back(source) if m.topic == "/scan"), key=lambda m: m.log_time)
    assert [m.log_time for m in stored] == [m.log_time for m in originals]
    encoding = encoding_of(family, detail)
    for got, orig, scan in zip(stored, originals, scans, strict=True):
        msg = decode_scan(got.data, encoding)
        np.testing.assert_array_equal(msg.ranges, expected_range(np.array(scan.ranges, np.float32)))
        np.testing.assert_array_equal(msg.intensities, np.array(scan.intensities, np.float32))
        assert msg.header.frame_id == scan.frame_id and msg.header.stamp.sec == scan.sec
        assert got.msgtype == orig.msgtype and got.publish_time == orig.publish_time


def test_connection_metadata_is_kept(tmp_path, chain, run_cli):
    for family, detail in (("mcap", "cdr"), ("rosbag1", "lz4"), ("rosbag2", "sqlite3")):
        source = write_recording(tmp_path / output_name(family, f"in{detail}"), family, detail, _scans(5))
        output = tmp_path / output_name(family, f"out{detail}")
        assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
        before = {m.topic: m.connection for m in read_back(source)}
        after = {m.topic: m.connection for m in read_back(output)}
        for topic, connection in before.items():
            if family == "mcap":
                assert after[topic]["schema"] == connection["schema"]
                assert after[topic]["metadata"] == connection["metadata"]
                assert after[topic]["encoding"] == connection["encoding"]
            else:
                assert after[topic] == connection
        assert after["/scan_filtered"] == {**before["/scan"], **({"sequence": 7} if family == "mcap" else {})}


def test_mcap_metadata_attachments_sequence_and_profile_are_kept(tmp_path, chain, run_cli):
    from mcap.reader import make_reader

    source = write_recording(tmp_path / "in.mcap", "mcap", "ros1", _scans(5))
    output = tmp_path / "out.mcap"
    assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
    with output.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros1"
        assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("robot", {"name": "testbot", "site": "lab"})]
        attachments = [(a.name, a.media_type, a.data, a.create_time, a.log_time) for a in reader.iter_attachments()]
        assert attachments == [("calib.yaml", "text/yaml", b"a: 1\n", 5, 6)]
    assert {m.connection["sequence"] for m in read_back(output)} == {7}


def test_replace_puts_filtered_scans_on_the_original_topic(tmp_path, chain, run_cli):
    scans = _scans(8)
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", scans)
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "--chain", chain, "--replace", "-q").exit_code == 0
    stored = read_back(output)
    assert "/scan_filtered" not in {m.topic for m in stored}
    scan_msgs = [decode_scan(m.data, "ros1") for m in stored if m.topic == "/scan"]
    assert len(scan_msgs) == len(scans)
    np.testing.assert_array_equal(scan_msgs[3].ranges, expected_range(np.array(scans[3].ranges, np.float32)))
    others = lambda msgs: sorted((m.topic, m.data) for m in msgs if m.topic != "/scan")  # noqa: E731
    assert others(stored) == others(read_back(source))


def test_output_topic_rename_topic_selection_and_per_topic_chains(tmp_path, chain, run_cli):
    front, rear = _scans(6), scans_from_batch(simulate_scans(6, beams=40, seed=9))
    source = write_recording(
        tmp_path / "two.mcap", "mcap", "cdr", front, topic="/front/scan", more_scans={"/rear/scan": rear}
    )
    empty_chain = tmp_path / "empty.yaml"
    empty_chain.write_text("")

    output = tmp_path / "out.mcap"
    result = run_cli(
        "filter", source, output, "--chain", f"/front/scan={chain}", "--output-topic", "/front/scan=/front/clean", "-q"
    )
    assert result.exit_code == 0, result.output
    topics = {m.topic for m in read_back(output)}
    assert "/front/clean" in topics and "/rear/scan_filtered" not in topics  # only the topic with a chain

    both = tmp_path / "both.mcap"
    result = run_cli("filter", source, both, "--chain", chain, "--chain", f"/rear/scan={empty_chain}", "-q")
    assert result.exit_code == 0, result.output
    stored = read_back(both)
    rear_out = sorted(m.data for m in stored if m.topic == "/rear/scan_filtered")
    assert rear_out == sorted(m.data for m in stored if m.topic == "/rear/scan")  # empty chain: unchanged
    front_out = [decode_scan(m.data, "cdr") for m in stored if m.topic == "/front/scan_filtered"]
    np.testing.assert_array_equal(front_out[0].ranges, expected_range(np.array(front[0].ranges, np.float32)))

    only = tmp_path / "only.mcap"
    assert run_cli("filter", source, only, "--chain", chain, "--topic", "/rear/scan", "-q").exit_code == 0
    assert {m.topic for m in read_back(only)} == {"/front/scan", "/rear/scan", "/rear/scan_filtered", "/tf", "/chatter"}


def test_empty_chain_passes_scans_through_byte_identical(tmp_path, run_cli):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    for family, detail in (("mcap", "cdr"), ("rosbag1", "bz2")):
        source = write_recording(tmp_path / output_name(family, "in"), family, detail, _scans(5))
        output = tmp_path / output_name(family, "out")
        assert run_cli("filter", source, output, "--chain", empty, "-q").exit_code == 0
        stored = read_back(output)
        filtered = sorted(m.data for m in stored if m.topic == "/scan_filtered")
        assert filtered == sorted(m.data for m in stored if m.topic == "/scan")


@pytest.mark.parametrize(
    "source_kind, target, converted",
    [
        (("mcap", "ros1"), "out.bag", False),
        (("rosbag1", "none"), "out.mcap", False),
        (("rosbag2", "sqlite3"), "out.mcap", False),
        (("mcap", "cdr"), "outdir", False),
        (("rosbag2", "mcap"), "out.bag", True),  # refused before issue 17; converted now (tests/convert)
        (("rosbag1", "none"), "outdir", True),
        (("mcap", "cdr"), "out.bag", True),
    ],
)
def test_cross_format(source_kind, target, converted, tmp_path, chain, run_cli):
    from decoded import decoded

    family, detail = source_kind
    scans = _scans(4)
    source = write_recording(tmp_path / output_name(family, "in"), family, detail, scans)
    output = tmp_path / target
    result = run_cli("filter", source, output, "--chain", chain, "-q")
    assert result.exit_code == 0, result.output
    if converted:  # every original field for field (header.seq aside), in the output family's encoding
        assert [m for m in decoded(output) if m.topic != "/scan_filtered"] == decoded(source)
    else:
        _originals_identical(source, output)
    assert len([m for m in read_back(output) if m.topic == "/scan_filtered"]) == len(scans)


def test_ros2_output_storage_option(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(3))
    for storage, suffix in (("sqlite3", ".db3"), ("mcap", ".mcap")):
        output = tmp_path / f"out_{storage}"
        args = ["filter", source, output, "--chain", chain, "-q"]
        assert run_cli(*args, *(["--storage", storage] if storage == "sqlite3" else [])).exit_code == 0
        assert [p.suffix for p in output.iterdir() if p.name != "metadata.yaml"] == [suffix]
    refused = run_cli("filter", source, tmp_path / "x.mcap", "--chain", chain, "--format", "rosbag2", "-q")
    assert refused.exit_code == 2 and "is named like an MCAP file" in refused.stderr  # not x.mcap/x.mcap.mcap
    assert not (tmp_path / "x.mcap").exists()
    assert run_cli("filter", source, tmp_path / "x", "--chain", chain, "--format", "rosbag2", "-q").exit_code == 0
    assert (tmp_path / "x" / "metadata.yaml").exists()


def test_bare_db3_inside_a_bag_directory_reads_the_bag(tmp_path, chain, run_cli):
    bag = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans(3))
    db3 = next(bag.glob("*.db3"))
    result = run_cli("filter", db3, tmp_path / "out.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["input_format"] == "rosbag2"


def test_existing_output_same_path_and_force(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(3))
    output = tmp_path / "out.mcap"
    output.write_bytes(b"old")
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 2 and "exists; use --force" in result.stderr
    assert output.read_bytes() == b"old"
    assert run_cli("filter", source, source, "--chain", chain, "--force").exit_code == 2
    assert run_cli("filter", source, output, "--chain", chain, "--force", "-q").exit_code == 0
    assert output.read_bytes()[:5] == b"\x89MCAP"
    bag_dir = write_recording(tmp_path / "bag", "rosbag2", "mcap", _scans(3))
    inside = run_cli("filter", bag_dir, bag_dir / "out.mcap", "--chain", chain)
    assert inside.exit_code == 2 and "inside the INPUT" in inside.stderr


@pytest.mark.parametrize(
    "setup, message, code",
    [
        ("missing", "no such file or directory", 2),
        ("empty", "empty file", 3),
        ("random", "not an MCAP file, ROS1 bag or ROS 2 bag", 3),
        ("dir", "without metadata.yaml", 3),
        ("v12", "is not supported; only ROS1 bag format 2.0", 3),
    ],
)
def test_bad_inputs_fail_with_one_line(setup, message, code, tmp_path, chain, run_cli):
    """A path that is not there is a usage mistake (2); content that is no recording is unreadable input (3)."""
    path = tmp_path / "input"
    if setup == "empty":
        path.write_bytes(b"")
    elif setup == "random":
        path.write_bytes(os.urandom(4096))
    elif setup == "dir":
        path.mkdir()
    elif setup == "v12":
        path.write_bytes(b"#ROSRECORD V1.2\n" + b"\0" * 100)
    result = run_cli("filter", path, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == code
    assert message in result.stderr and result.stderr.count("\n") == 1
    assert not (tmp_path / "out.mcap").exists()


def test_bad_chain_and_options_write_nothing(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(3))
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper: 3}}\n")
    cases = [
        (["--chain", bad], "has no parameter 'upper'"),
        (["--chain", tmp_path / "nope.yaml"], "chain file not found"),
        (["--chain", chain, "--topic", "/nothing"], "topic /nothing is not in the recording"),
        (["--chain", chain, "--topic", "/chatter"], "holds std_msgs/msg/String"),
        (["--chain", chain, "--disable", "nofilter"], "--disable nofilter: no filter of that name"),
        (["--chain", chain, "--output-topic", "/scan"], "write SRC=DST"),
        (["--chain", chain, "--output-topic", "/scan=/chatter"], "already has topic /chatter"),
    ]
    for args, message in cases:
        output = tmp_path / "out.mcap"
        result = run_cli("filter", source, output, *args)
        assert result.exit_code == 2, (args, result.output)
        assert message in result.stderr, (args, result.stderr)
        assert not output.exists() and not list(tmp_path.glob(".out.mcap*"))
    result = run_cli("filter", source, tmp_path / "out.xyz", "--chain", chain)
    assert result.exit_code == 2 and "cannot tell the output format" in result.stderr


def test_refiltering_an_output_needs_a_new_topic_name(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(3))
    once = tmp_path / "once.mcap"
    assert run_cli("filter", source, once, "--chain", chain, "--topic", "/scan", "-q").exit_code == 0
    result = run_cli("filter", once, tmp_path / "twice.mcap", "--chain", chain)
    assert result.exit_code == 2 and "already has topic /scan_filtered" in result.stderr
    ok = run_cli(
        "filter",
        once,
        tmp_path / "twice.mcap",
        "--chain",
        chain,
        "--topic",
        "/scan",
        "--output-topic",
        "/scan=/scan_again",
        "-q",
    )
    assert ok.exit_code == 0


def test_batch_size_does_not_change_output(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", _scans(23))
    outputs = []
    for size in (1, 7, 1000):
        output = tmp_path / f"out{size}.bag"
        assert run_cli("filter", source, output, "--chain", chain, "--batch-size", size, "-q").exit_code == 0
        outputs.append(sorted((m.topic, m.log_time, m.data) for m in read_back(output)))
    assert outputs[0] == outputs[1] == outputs[2]


def test_summary_text_and_json(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(10))
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 0
    assert "/scan -> /scan_filtered: 10 scans in, 10 out, 0 dropped" in result.stderr
    summary = json.loads(run_cli("filter", source, tmp_path / "o2.mcap", "--chain", chain, "--json").stdout)
    topic = summary["topics"][0]
    assert summary["messages_in"] == 16 and summary["messages_written"] == 26
    assert topic["filters"][0]["name"] == "range" and topic["filters"][0]["beams_changed"] > 0


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scanbatch", *args], capture_output=True, **kwargs)


def test_stdin_to_stdout_pipeline_as_real_processes(tmp_path, chain):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(12))
    done = _run(["filter", "-", "-", "--chain", str(chain)], input=source.read_bytes())
    assert done.returncode == 0, done.stderr
    output = tmp_path / "piped.mcap"
    output.write_bytes(done.stdout)
    assert len([m for m in read_back(output) if m.topic == "/scan_filtered"]) == 12
    _originals_identical(source, output)
    bad = _run(["filter", str(tmp_path / "none.mcap"), str(tmp_path / "o.mcap"), "--chain", str(chain)])
    assert bad.returncode == 2 and bad.stderr.decode().startswith("scanbatch: error:")
    assert b"Traceback" not in bad.stderr


def test_real_psen_recording_with_changing_beam_counts(tmp_path, chain, run_cli):
    source = DATA / "real" / "psen_scan_v2_template_success.bag"
    output = tmp_path / "psen.bag"
    result = run_cli("filter", source, output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    topic = json.loads(result.stdout)["topics"][0]
    assert topic["topic"] == "/laser_scanner/scan" and topic["scans_in"] == topic["scans_out"] == 794
    _originals_identical(source, output, "/laser_scanner/scan_filtered")
    stored = read_back(output)
    originals = sorted((m for m in stored if m.topic == "/laser_scanner/scan"), key=lambda m: m.log_time)
    filtered = sorted((m for m in stored if m.topic == "/laser_scanner/scan_filtered"), key=lambda m: m.log_time)
    beams = set()
    for orig, got in zip(originals, filtered, strict=True):
        a, b = decode_scan(orig.data, "ros1"), decode_scan(got.data, "ros1")
        beams.add(len(a.ranges))
        np.testing.assert_array_equal(b.ranges, expected_range(a.ranges))
    assert beams == {250, 500}


def test_mcap_output_summary_matches_its_content(tmp_path, chain, run_cli):
    """Copied chunks and new chunks are all indexed: statistics, chunk indexes and message indexes agree."""
    from mcap.reader import make_reader

    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(40))
    output = tmp_path / "out.mcap"
    assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
    with output.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=True))
    counts: dict[int, int] = {}
    for _, channel, _ in messages:
        counts[channel.id] = counts.get(channel.id, 0) + 1
    assert summary.statistics.message_count == len(messages) == 40 * 2 + 6
    assert summary.statistics.channel_message_counts == counts
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) >= 2
    assert [m.log_time for _, _, m in messages] == sorted(m.log_time for _, _, m in messages)
    indexed = sum(len(i.message_index_offsets) for i in summary.chunk_indexes)
    assert indexed >= len(counts)
