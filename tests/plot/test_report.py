"""scanbatch filter --report: a self-contained page with the per-filter table and the figures."""

from __future__ import annotations

import base64
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from recordings import scans_from_batch, write_recording

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import load_chain
from scanbatch.filters.base import FilterContext
from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 4.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
- name: dark
  type: laser_filters/LaserScanIntensityFilter
  params: {lower_threshold: 3000, upper_threshold: 100000}
- name: spare
  type: laser_filters/LaserScanRangeFilter
  enabled: false
  params: {lower_threshold: 1.0, upper_threshold: 2.0}
"""
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def recording(tmp_path) -> Path:
    batch = simulate_scans(24, beams=120, fov=4.7, seed=5, rate=10.0)
    return write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(batch))


@pytest.fixture
def chain_file(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _run(run_cli, recording, chain_file, tmp_path, report: str):
    result = run_cli(
        "filter", recording, tmp_path / "out.mcap", "--chain", chain_file, "--json", "--report", tmp_path / report
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def _images(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", text)]


def test_html_report_holds_the_table_numbers_and_both_figures(run_cli, recording, chain_file, tmp_path):
    summary = _run(run_cli, recording, chain_file, tmp_path, "run.html")
    page = (tmp_path / "run.html").read_text()
    assert page.startswith("<!doctype html>") and page.rstrip().endswith("</html>")
    topic = summary["topics"][0]
    assert f"{topic['scans_in']} scans in, {topic['scans_out']} out, 0 dropped by the chain" in page
    table = page.split("<th>filter</th><th>type</th>")[1].split("</table>")[0]  # the statistics table
    rows = re.findall(r"<tr(?: class=\"disabled\")?>(.*?)</tr>", table)
    cells = [re.findall(r"<td[^>]*>(.*?)</td>", row) for row in rows]
    assert [c[0] for c in cells] == ["range", "dark", "spare"]
    for stats, row in zip(topic["filters"], cells):
        assert int(row[2]) == stats["scans"]
        assert int(row[3]) == stats["beams_changed"]
        assert row[4] == f"{stats['beams_changed'] / stats['scans']:.1f}" if stats["scans"] else row[4] == "0.0"
        assert int(row[6]) == stats["scans_failed"]
    assert cells[2][1] == "LaserScanRangeFilter (disabled)"
    images = _images(page)
    assert len(images) == 2 and all(image.startswith(PNG) for image in images)
    assert "src=" in page and "http" not in page.split("<body>")[1]  # nothing fetched from elsewhere


def test_report_max_per_scan_is_the_chain_on_each_scan(run_cli, recording, chain_file, tmp_path):
    _run(run_cli, recording, chain_file, tmp_path, "run.md")
    page = (tmp_path / "run.md").read_text()
    batch = simulate_scans(24, beams=120, fov=4.7, seed=5, rate=10.0)
    per_scan = []
    for i in range(len(batch)):
        chain = FilterChain(load_chain(chain_file))
        chain.update(batch.select(np.array([i])), FilterContext())
        per_scan.append([s.beams_changed for s in chain.stats if s.enabled])
    per_scan = np.array(per_scan)
    total = per_scan.sum(axis=0)
    assert (
        f"| range | LaserScanRangeFilter | 24 | {total[0]} | {total[0] / 24:.1f} | {per_scan[:, 0].max()} | 0 |" in page
    )
    assert (
        f"| dark | LaserScanIntensityFilter | 24 | {total[1]} | {total[1] / 24:.1f} | {per_scan[:, 1].max()} | 0 |"
        in page
    )
    assert "| spare | LaserScanRangeFilter (disabled) | 0 | 0 | 0.0 | 0 | 0 |" in page
    images = _images(page)
    assert len(images) == 2 and all(image.startswith(PNG) for image in images)
    assert page.count("![") == 2


def _job(recording, chain_file, tmp_path, record: bool):
    """The job over the recording into a real MCAP output."""
    from scanbatch.chain.chain_set import ChainSet
    from scanbatch.io import MCAP, open_reader, open_writer
    from scanbatch.job import FilterOptions, run_job

    chains = ChainSet({None: load_chain(chain_file)})
    reader = open_reader(str(recording))
    try:
        writer = open_writer(tmp_path / "out.mcap", MCAP, reader.info)
        return chains, run_job(reader, writer, FilterOptions(chains, record=record), "out.mcap", MCAP)
    finally:
        reader.close()


def test_report_sections_carry_the_most_changed_scan(recording, chain_file, tmp_path):
    from scanbatch.report.page import build_sections

    chains, result = _job(recording, chain_file, tmp_path, record=True)
    (section,) = build_sections(result, chains)
    recorder = result.records["/scan"]
    totals = recorder.changed.sum(axis=1)
    assert recorder.worst_position == int(np.argmax(totals))
    assert [f.title for f in section.figures] == ["Timeline", "The scan the chain changed most"]
    assert [r.max_in_scan for r in section.rows] == [*recorder.changed.max(axis=0).tolist(), 0]


@pytest.mark.parametrize(
    ("name", "message"), [("run.pdf", "write a .html or .md file"), ("no/dir/run.html", "no such directory")]
)
def test_bad_report_paths_exit_2_before_any_output(run_cli, recording, chain_file, tmp_path, name, message):
    result = run_cli("filter", recording, tmp_path / "out.mcap", "--chain", chain_file, "--report", tmp_path / name)
    assert result.exit_code == 2 and message in result.output
    assert not (tmp_path / "out.mcap").exists()


def test_report_without_matplotlib_is_written_without_figures(run_cli, recording, chain_file, tmp_path, monkeypatch):
    """Issue 13 item 19: the run is not aborted; the page and stderr say why the figures are missing and how to
    install them, from PyPI and from a clone."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    result = run_cli("filter", recording, tmp_path / "out.mcap", "--chain", chain_file, "--report", tmp_path / "r.html")
    assert result.exit_code == 0, result.output
    assert "figures left out: matplotlib is not installed" in result.stderr
    assert "pip install 'scanbatch[plot]'" in result.stderr and "pip install '.[plot]'" in result.stderr
    page = (tmp_path / "r.html").read_text()
    assert "figures left out" in page and not _images(page) and "<th>filter</th><th>type</th>" in page
    assert (tmp_path / "out.mcap").exists()
    plot = run_cli("plot", recording, "-o", tmp_path / "p.png")
    assert plot.exit_code == 2 and "pip install '.[plot]'" in plot.stderr


def test_report_names_version_command_input_totals_and_effective_parameters(run_cli, recording, chain_file, tmp_path):
    from scanbatch import __version__

    summary = _run(run_cli, recording, chain_file, tmp_path, "run.md")
    page = (tmp_path / "run.md").read_text()
    assert f"- scanbatch: `{__version__}`" in page
    command = f"scanbatch filter {recording} {tmp_path / 'out.mcap'} --chain {chain_file} --json --report"
    assert f"- command: `{command} {tmp_path / 'run.md'}`" in page
    size = recording.stat().st_size
    assert f"- input: `{recording} (mcap, zstd chunks, {size:,} bytes, 2.300 s from " in page  # 24 scans at 10 Hz
    topic = summary["topics"][0]
    share = 100 * (topic["beams_changed"] + topic["beams_dropped"]) / topic["beams_in"]
    assert f"{topic['beams_in']} beams in; the chain changed {topic['beams_changed']} ({share:.2f}%)" in page
    params = page.split("### Effective parameters")[1]
    assert "| range | upper_threshold | 4.0 |" in params and "| range | lower_replacement_value | .nan |" in params
    assert "| dark | lower_threshold | 3000.0 |" in params
    assert "| dark | invert | false (default) |" in params  # ROS1 (Noetic) defaults filled in
    assert "| spare | upper_replacement_value | 100000.0 (default) |" in params  # Noetic's, not ROS 2's NaN
    assert "disp_histogram | 1 (default)" in params


def test_filter_without_report_records_nothing(recording, chain_file, tmp_path):
    chains, result = _job(recording, chain_file, tmp_path, record=False)
    assert result.records == {} and all(chain.recorder is None for chain in chains)
    assert result.summary.topics[0].scans_in == 24


def test_report_of_a_frame_aware_chain(run_cli, tmp_path):
    """The footprint filter needs /tf_static: the run and the report's replay of its scan both have it."""
    from recordings import Scan

    scans = [
        Scan([0.25, 0.4, 1.0, 0.6, 0.3], angle_min=-1.5707964, angle_increment=0.7853982, sec=100 + k) for k in range(3)
    ]
    laser = {"parent": "base_link", "child": "laser", "x": 0.2, "y": 0.0, "z": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0}
    laser |= {"qw": 1.0, "stamp_sec": 100, "stamp_nsec": 0, "static": True}
    source = write_recording(tmp_path / "tf.mcap", "mcap", "cdr", scans, transforms=[laser])
    chain = tmp_path / "foot.yaml"
    chain.write_text(
        "scan_filter_chain:\n- name: foot\n  type: laser_filters/LaserScanFootprintFilter\n"
        "  params: {inscribed_radius: 0.5}\n"
    )
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "-q", "--report", tmp_path / "r.md")
    assert result.exit_code == 0, result.output
    page = (tmp_path / "r.md").read_text()
    assert "| foot | LaserScanFootprintFilter | 3 | 9 | 3.0 | 3 | 0 |" in page
    assert len(_images(page)) == 2
