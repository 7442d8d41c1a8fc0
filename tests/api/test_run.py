"""filter_recording: the command line's filter as a function, with the same checks, outputs and words."""

from __future__ import annotations

import json
import warnings

import pytest
from recordings import Scan, read_back, write_recording

import scanbatch

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 2.0}
"""


def _source(tmp_path):
    scans = [Scan([0.3, 1.0, 1.5, 2.5, 0.7], sec=100 + k) for k in range(6)]
    return write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)


def test_the_same_output_and_summary_as_the_command_line(tmp_path, run_cli):
    source = _source(tmp_path)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    summary = scanbatch.filter_recording(source, tmp_path / "api.mcap", chain=chain)
    result = run_cli("filter", source, tmp_path / "cli.mcap", "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    document = json.loads(result.stdout)
    assert summary.messages_in == document["messages_in"] and summary.messages_written == document["messages_written"]
    (topic,) = summary.topics
    assert (topic.scans_in, topic.scans_out, topic.beams_changed) == (6, 6, 12)
    assert topic.beams_changed == document["topics"][0]["beams_changed"] and not summary.data_lost

    def messages(path):
        return [(m.topic, m.log_time, m.data) for m in read_back(path)]

    assert messages(tmp_path / "api.mcap") == messages(tmp_path / "cli.mcap")


def test_outputs_are_checked_before_anything_is_written(tmp_path):
    source = _source(tmp_path)
    taken = tmp_path / "out.mcap"
    taken.write_bytes(b"mine")
    with pytest.raises(scanbatch.ScanbatchError, match="exists; use --force"):
        scanbatch.filter_recording(source, taken, chain=CHAIN)
    with pytest.raises(scanbatch.ScanbatchError, match="is the INPUT"):
        scanbatch.filter_recording(source, source, chain=CHAIN, force=True)
    with pytest.raises(scanbatch.ScanbatchError, match="topic /nope is not in the recording"):
        scanbatch.filter_recording(source, tmp_path / "new.mcap", chain=CHAIN, topics=["/nope"])
    assert taken.read_bytes() == b"mine" and not (tmp_path / "new.mcap").exists()
    summary = scanbatch.filter_recording(source, taken, chain=CHAIN, force=True, compression="lz4")
    assert summary.output_format == "mcap" and taken.read_bytes()[:8] == b"\x89MCAP0\r\n"
    with pytest.raises(scanbatch.ScanbatchError, match="is named like an MCAP file"):
        scanbatch.filter_recording(source, taken, chain=CHAIN, force=True, format="rosbag1")


def test_per_topic_chains_nodes_and_options(tmp_path):
    scans = [Scan([0.3, 1.0, 1.5], sec=100 + k) for k in range(3)]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans, more_scans={"/rear": scans})
    two = """front_filter:
  ros__parameters:
    filter1: {name: front, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 0.5}}
rear_filter:
  ros__parameters:
    filter1: {name: rear, type: laser_filters/LaserScanRangeFilter, params: {lower_threshold: 1.2}}
"""
    summary = scanbatch.filter_recording(
        source,
        tmp_path / "out.mcap",
        chain={None: two},
        node={"/scan": "front_filter", "/rear": "rear_filter"},
        output_topics={"/rear": "/rear_clean"},
    )
    by_topic = {t.topic: t for t in summary.topics}
    assert by_topic["/scan"].filters[0].name == "front" and by_topic["/rear"].filters[0].name == "rear"
    assert by_topic["/rear"].output_topic == "/rear_clean"
    assert {m.topic for m in read_back(tmp_path / "out.mcap")} >= {"/scan_filtered", "/rear_clean"}


def test_warnings_go_to_the_callback_or_pythons_warnings_and_strict_refuses(tmp_path):
    source = _source(tmp_path)
    empty = "scan_filter_chain: []\n"
    said: list[str] = []
    scanbatch.filter_recording(source, tmp_path / "a.mcap", chain=empty, on_warning=said.append)
    assert said == ["<chain text>: the chain holds no filter: every scan would be written unchanged"]
    with pytest.warns(scanbatch.ChainWarning, match="holds no filter"):
        scanbatch.filter_recording(source, tmp_path / "b.mcap", chain=empty)
    with warnings.catch_warnings(), pytest.raises(scanbatch.ScanbatchError, match=r"\(refused: --strict\)"):
        warnings.simplefilter("ignore")
        scanbatch.filter_recording(source, tmp_path / "c.mcap", chain=empty, strict=True)
    assert not (tmp_path / "c.mcap").exists()


def test_a_report_beside_the_output(tmp_path):
    source = _source(tmp_path)
    said: list[str] = []
    scanbatch.filter_recording(
        source, tmp_path / "out.mcap", chain=CHAIN, report=tmp_path / "run.md", on_warning=said.append
    )
    page = (tmp_path / "run.md").read_text()
    assert "## /scan → /scan_filtered" in page and "scanbatch.filter_recording(" in page and not said


def test_an_mcap_already_opened_is_read_as_its_path_would_be(tmp_path):
    source = _source(tmp_path)
    from_path = scanbatch.filter_recording(source, tmp_path / "a.mcap", chain=CHAIN)
    with open(source, "rb") as opened:  # as fsspec opens an object: a seekable binary file, no path
        from_stream = scanbatch.filter_recording("s3://bucket/in.mcap", tmp_path / "b.mcap", CHAIN, opened=opened)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    assert from_stream.input == "s3://bucket/in.mcap" and from_stream.topics == from_path.topics
