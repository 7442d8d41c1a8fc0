"""--start/--end and the topic patterns on real recordings of every family, read back by rosbags and mcap."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
from busy import BOX_CHAIN, MEDIAN_CHAIN, RANGE_CHAIN, T0, S, busy_recording
from decoded import decoded
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

import scanbatch

FAMILIES = [
    ("mcap", "cdr", "in.mcap"),
    ("mcap", "ros1", "in.mcap"),
    ("rosbag1", "none", "in.bag"),
    ("rosbag1", "lz4", "in.bag"),
    ("rosbag2", "sqlite3", "in"),
    ("rosbag2", "mcap", "in"),
]
OUT = {"mcap": "out.mcap", "rosbag1": "out.bag", "rosbag2": "out"}
START, END = T0 + 5 * S, T0 + 12 * S + S // 2


def _chain(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(text)
    return path


def _filter(run_cli, source, output, chain, *options):
    result = run_cli("filter", source, output, "-c", chain, "--json", "-q", *options)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def _originals(path: Path, filtered: str = "/scan_filtered"):
    return [m for m in decoded(path) if m.topic != filtered]


def _filtered(path: Path, filtered: str = "/scan_filtered"):
    return [m for m in decoded(path) if m.topic == filtered]


@pytest.mark.parametrize(("family", "detail", "name"), FAMILIES)
def test_a_cut_keeps_the_range_and_the_state_before_it(family, detail, name, tmp_path, run_cli):
    source = busy_recording(tmp_path / name, family, detail)
    out = tmp_path / OUT[family]
    doc = _filter(run_cli, source, out, _chain(tmp_path, RANGE_CHAIN), "--start", "5", "--end", "12.5")
    everything = decoded(source)
    in_range = [m for m in everything if START <= m.log_time < END]
    static = [m for m in everything if m.topic == "/tf_static"]
    latest_map = [m for m in everything if m.topic == "/map" and m.log_time < START][-1:]
    assert _originals(out) == sorted(static + latest_map + in_range, key=lambda m: (m.log_time, m.topic, repr(m.value)))
    selection = doc["selection"]
    assert (selection["start_ns"], selection["end_ns"]) == (START, END)
    assert selection["kept_before_start"] == 2
    assert selection["outside_range"] == len(everything) - len(in_range) - 2
    assert selection["left_out"] == {}
    untrimmed = tmp_path / ("whole_" + OUT[family])
    _filter(run_cli, source, untrimmed, _chain(tmp_path, RANGE_CHAIN))
    assert _filtered(out) == [m for m in _filtered(untrimmed) if START <= m.log_time < END]
    assert len(_filtered(out)) == 75 == doc["topics"][0]["scans_in"]


@pytest.mark.parametrize(("family", "detail", "name"), [FAMILIES[0], FAMILIES[3], FAMILIES[4]])
def test_stateful_filters_see_only_the_range(family, detail, name, tmp_path, run_cli):
    source = busy_recording(tmp_path / name, family, detail)
    cut_before = busy_recording(tmp_path / ("cut_" + name), family, detail, only=(START, END))
    chain = _chain(tmp_path, MEDIAN_CHAIN)
    out, reference, whole = (tmp_path / (k + OUT[family]) for k in ("a_", "b_", "c_"))
    _filter(run_cli, source, out, chain, "--start", "5", "--end", "12.5")
    _filter(run_cli, cut_before, reference, chain)
    _filter(run_cli, source, whole, chain)
    assert _filtered(out) == _filtered(reference)
    restricted = [m for m in _filtered(whole) if START <= m.log_time < END]
    assert _filtered(out)[2:] == restricted[2:] and _filtered(out)[:2] != restricted[:2]  # the median's history


@pytest.mark.parametrize(("family", "detail", "name"), [FAMILIES[0], FAMILIES[2], FAMILIES[5]])
def test_frame_aware_filters_see_the_transforms_before_start(family, detail, name, tmp_path, run_cli):
    source = busy_recording(tmp_path / name, family, detail)
    chain = _chain(tmp_path, BOX_CHAIN)
    out, whole = tmp_path / ("a_" + OUT[family]), tmp_path / ("b_" + OUT[family])
    doc = _filter(run_cli, source, out, chain, "--start", "5", "--end", "12.5")
    _filter(run_cli, source, whole, chain)
    assert _filtered(out) == [m for m in _filtered(whole) if START <= m.log_time < END]
    assert doc["topics"][0]["scans_dropped"] == 0 and doc["topics"][0]["scans_out"] == 75
    assert doc["transforms"]["lookup_failures"] == {}


def _mcap_chunks(path: Path) -> list[Chunk]:
    with path.open("rb") as stream:
        return [r for r in StreamReader(stream, skip_magic=False, emit_chunks=True).records if isinstance(r, Chunk)]


def _bag_chunks(path: Path) -> list[tuple[int, int, bytes]]:
    """(start, end, data) of each chunk of a ROS1 bag, through rosbags' index."""
    from rosbags.rosbag1 import Reader

    out = []
    with Reader(path) as reader, path.open("rb") as stream:
        for info in reader.chunk_infos:
            stream.seek(info.pos)
            header_len = int.from_bytes(stream.read(4), "little")
            stream.seek(header_len, 1)
            data_len = int.from_bytes(stream.read(4), "little")
            out.append((info.start_time, info.end_time, stream.read(data_len)))
    return out


@pytest.mark.parametrize(("family", "detail", "name"), [FAMILIES[0], FAMILIES[2], ("rosbag1", "bz2", "in.bag")])
def test_chunks_inside_the_range_travel_byte_for_byte(family, detail, name, tmp_path, run_cli):
    source = busy_recording(tmp_path / name, family, detail, chunk_size=8_000)
    out = tmp_path / OUT[family]
    _filter(run_cli, source, out, _chain(tmp_path, RANGE_CHAIN), "--start", "5", "--end", "12.5")
    if family == "mcap":
        chunks = [(c.message_start_time, c.message_end_time, c.data) for c in _mcap_chunks(source)]
        written = {c.data for c in _mcap_chunks(out)}
    else:
        chunks, written = _bag_chunks(source), {data for _, _, data in _bag_chunks(out)}
    inside = [data for first, last, data in chunks if first >= START and last < END]
    edges = [data for first, last, data in chunks if first < START <= last or first < END <= last]
    assert len(inside) >= 5 and edges
    assert all(data in written for data in inside)
    assert not any(data in written for data in edges)


def test_topic_patterns_choose_the_originals_and_the_filtered_topics_are_always_written(tmp_path, run_cli):
    source = busy_recording(tmp_path / "in.mcap", "mcap", "cdr")
    chain = _chain(tmp_path, BOX_CHAIN)
    out = tmp_path / "out.mcap"
    doc = _filter(run_cli, source, out, chain, "--exclude-topic-regex", "/scan", "--exclude-topic-regex", "/tf|/cam.*")
    counts = Counter(m.topic for m in decoded(out))
    assert counts == {"/scan_filtered": 200, "/tf_static": 1, "/map": 2, "/status": 20}
    assert doc["topics"][0]["scans_out"] == 200  # the scans excluded as originals are filtered all the same
    assert doc["selection"]["left_out"] == {
        "/scan": {"why": "matched by --exclude-topic-regex", "messages": 200},
        "/tf": {"why": "matched by --exclude-topic-regex", "messages": 420},
        "/camera/status": {"why": "matched by --exclude-topic-regex", "messages": 100},
    }
    only = tmp_path / "only.mcap"
    doc = _filter(run_cli, source, only, chain, "--include-topic-regex", "/tf.*", "--include-topic-regex", "/nothing")
    assert Counter(m.topic for m in decoded(only)) == {"/scan_filtered": 200, "/tf": 420, "/tf_static": 1}
    assert set(doc["selection"]["left_out"]) == {"/scan", "/map", "/status", "/camera/status"}
    assert "--include-topic-regex '/nothing' matches no topic of the recording" in doc["selection"]["notes"]


def test_the_summary_says_what_was_left_out(tmp_path, run_cli):
    source = busy_recording(tmp_path / "in.bag", "rosbag1", "lz4")
    chain = _chain(tmp_path, RANGE_CHAIN)
    result = run_cli(
        "filter", source, tmp_path / "out.bag", "-c", chain, "--start", "5", "--exclude-topic-regex", "/c.*"
    )
    assert result.exit_code == 0, result.output
    assert "left out: /camera/status (matched by --exclude-topic-regex, 100 messages)" in result.stderr
    assert "range: 5.000 s after the first message" in result.stderr


@pytest.mark.parametrize(
    ("options", "words"),
    [
        (["--start", "12", "--end", "5"], "--start 12 is not before --end 5"),
        (["--start", "1700000100"], "--start 1700000100 (2023-11-14T22:15:00Z) is after the recording's last message"),
        (["--end", "1600000000"], "--end 1600000000 (2020-09-13T12:26:40Z) is not after the recording's first message"),
        (["--start", "1700000000500000000"], "scanbatch takes seconds, not nanoseconds"),
        (["--start", "2023-11-14T22:13:25"], "say which time zone"),
        (["--include-topic-regex", "/scan("], "--include-topic-regex '/scan(': not a regular expression"),
        (["--exclude-topic-regex", "*"], "--exclude-topic-regex '*': not a regular expression"),
        (["--include-topic-regex", "/a", "--exclude-topic-regex", "/b"], "use --include-topic-regex or --exclude"),
    ],
)
def test_bad_choices_are_one_line_and_exit_2_before_anything_is_written(options, words, tmp_path, run_cli):
    source = busy_recording(tmp_path / "in.mcap", "mcap", "cdr")
    out = tmp_path / "out.mcap"
    result = run_cli("filter", source, out, "-c", _chain(tmp_path, RANGE_CHAIN), *options)
    assert result.exit_code == 2
    assert words in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not out.exists()


def test_a_stream_is_cut_at_its_own_first_message(tmp_path):
    import subprocess
    import sys

    source = busy_recording(tmp_path / "in.mcap", "mcap", "cdr")
    chain = _chain(tmp_path, RANGE_CHAIN)
    done = subprocess.run(
        [sys.executable, "-m", "scanbatch", "filter", "-", "-", "-c", str(chain), "--start", "5", "--end", "12.5"],
        input=source.read_bytes(),
        capture_output=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    out = tmp_path / "piped.mcap"
    out.write_bytes(done.stdout)
    assert Counter(m.topic for m in decoded(out))["/scan_filtered"] == 75
    assert min(m.log_time for m in decoded(out) if m.topic == "/scan") == START


def test_the_api_cuts_as_the_cli_does(tmp_path, run_cli):
    source = busy_recording(tmp_path / "in.mcap", "mcap", "cdr")
    chain = _chain(tmp_path, RANGE_CHAIN)
    summary = scanbatch.filter_recording(
        source, tmp_path / "api.mcap", chain=chain, start=5, end="12.5s", exclude_topics=["/camera/.*"]
    )
    _filter(
        run_cli,
        source,
        tmp_path / "cli.mcap",
        chain,
        "--start",
        "5",
        "--end",
        "12.5s",
        "--exclude-topic-regex",
        "/camera/.*",
    )
    assert decoded(tmp_path / "api.mcap") == decoded(tmp_path / "cli.mcap")
    assert summary.selection.left_out["/camera/status"]["messages"] == 100
    assert summary.selection.start_ns == START
