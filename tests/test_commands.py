"""`scanbatch info`, `filters` and `check`."""

from __future__ import annotations

import json

from conftest import needs_shared
from recordings import output_name, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans


def test_info_text_and_json(tmp_path, run_cli):
    scans = scans_from_batch(simulate_scans(41, beams=64, rate=20.0))
    for family, detail in (("mcap", "cdr"), ("rosbag1", "lz4"), ("rosbag2", "sqlite3")):
        source = write_recording(tmp_path / output_name(family, f"in{detail}"), family, detail, scans)
        text = run_cli("info", source)
        assert text.exit_code == 0, text.output
        assert "/scan: sensor_msgs" in text.stdout and "41 messages, 20.00 Hz" in text.stdout
        assert "first scan: frame laser, 64 beams" in text.stdout
        info = json.loads(run_cli("info", source, "--json").stdout)
        assert info["format"] == family and info["read"] == "summary"
        topics = {t["topic"]: t for t in info["topics"]}
        assert topics["/scan"]["messages"] == 41 and topics["/scan"]["first_scan"]["beams"] == 64
        assert topics["/chatter"]["messages"] == 3 and topics["/chatter"]["first_scan"] is None
        assert abs(info["duration_s"] - 2.0) < 1e-6
    assert info["storage"] == "sqlite3"


def test_info_real_psen_bag(run_cli):
    """Its driver changes the beam count mid-topic: the first scan has 500, --full sees 250 too."""
    real = needs_shared("data/real")
    info = json.loads(run_cli("info", real / "psen_scan_v2_template.bag", "--json").stdout)
    scan = next(t for t in info["topics"] if t["topic"] == "/laser_scanner/scan")
    assert scan["messages"] == 1856 and scan["type"] == "sensor_msgs/LaserScan"
    assert scan["first_scan"]["beams"] == 500 and scan["beam_counts_seen"] is None
    full = json.loads(run_cli("info", real / "psen_scan_v2_template.bag", "--json", "--full").stdout)
    scan = next(t for t in full["topics"] if t["topic"] == "/laser_scanner/scan")
    assert scan["beam_counts_seen"] == [250, 500] and scan["frame_ids_seen"] == ["laser_1_scan"]


def test_info_bad_path(tmp_path, run_cli):
    result = run_cli("info", tmp_path / "missing.bag")
    assert result.exit_code == 2 and "no such file" in result.stderr


def test_filters_lists_parameters_defaults_and_differences(run_cli):
    text = run_cli("filters")
    assert text.exit_code == 0
    assert "laser_filters/LaserScanRangeFilter" in text.stdout
    assert "lower_replacement_value (float, default 0.0 (ROS1), .nan (ROS 2))" in text.stdout
    entries = {e["type"]: e for e in json.loads(run_cli("filters", "--json").stdout)}
    intensity = {p["name"]: p for p in entries["laser_filters/LaserScanIntensityFilter"]["parameters"]}
    assert intensity["invert"]["releases"] == ["ros1"]
    assert intensity["lower_threshold"]["defaults"] == {"ros1": 8000.0, "ros2": 8000.0}
    assert all(e["purpose"] for e in entries.values())


def test_check(tmp_path, run_cli):
    good = tmp_path / "good.yaml"
    good.write_text("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 3}}\n")
    result = run_cli("check", good)
    assert result.exit_code == 0 and "ok, 1 filters, read as ros1" in result.stdout
    assert "read as ros2" in run_cli("check", good, "--compat", "ros2").stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: x}}\n")
    result = run_cli("check", bad)
    assert (
        result.exit_code == 2 and f"{bad}:1: filter 'r': parameter 'upper_threshold' must be a number" in result.stderr
    )
