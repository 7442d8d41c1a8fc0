"""`scanbatch info`, `filters` and `check`."""

from __future__ import annotations

import json

from conftest import REAL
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
    info = json.loads(run_cli("info", REAL / "psen_scan_v2_template_success.bag", "--json").stdout)
    scan = next(t for t in info["topics"] if t["topic"] == "/laser_scanner/scan")
    assert scan["messages"] == 794 and scan["type"] == "sensor_msgs/LaserScan"
    assert scan["first_scan"]["beams"] == 500 and scan["beam_counts_seen"] is None
    full = json.loads(run_cli("info", REAL / "psen_scan_v2_template_success.bag", "--json", "--full").stdout)
    scan = next(t for t in full["topics"] if t["topic"] == "/laser_scanner/scan")
    assert scan["beam_counts_seen"] == [250, 500] and scan["frame_ids_seen"] == ["laser_1_scan"]


def test_info_bad_path(tmp_path, run_cli):
    result = run_cli("info", tmp_path / "missing.bag")
    assert result.exit_code == 2 and "no such file" in result.stderr


def test_filters_lists_one_line_per_type_and_shows_one_by_name_or_prefix(run_cli):
    listing = run_cli("filters")
    assert listing.exit_code == 0
    lines = listing.stdout.splitlines()
    entries = {e["type"]: e for e in json.loads(run_cli("filters", "--json").stdout)}
    assert len(lines) == len(entries) + 1 and "scanbatch filters NAME" in lines[-1]
    assert (
        lines[0].startswith("laser_filters/InterpolationFilter ")
        and entries["laser_filters/InterpolationFilter"]["purpose"] in lines[0]
    )
    for name in ("ScanShadowsFilter", "laser_filters/ScanShadowsFilter", "scanshadows", "Shadows"):
        one = run_cli("filters", name)
        assert one.exit_code == 0, name
        assert one.stdout.startswith("laser_filters/ScanShadowsFilter\n")
        assert "  - min_angle (float, default required, in [0.0, 90.0])" in one.stdout
        assert "Differences from the C++ package: min_angle outside 0..90" in one.stdout
        assert "laser_filters/LaserScanSpeckleFilter" not in one.stdout
    both = run_cli("filters", "LaserScanAngularBounds")  # a prefix of two: both, in full
    assert both.stdout.count("\nlaser_filters/") == 1 and "AngularBoundsFilterInPlace\n" in both.stdout
    text = run_cli("filters", "LaserScanRangeFilter").stdout
    assert "lower_replacement_value (float, default 0.0 (ROS1), .nan (ROS 2))" in text
    intensity = {p["name"]: p for p in json.loads(run_cli("filters", "intensity", "--json").stdout)[0]["parameters"]}
    assert intensity["invert"]["releases"] == ["ros1"]
    assert intensity["lower_threshold"]["defaults"] == {"ros1": 8000.0, "ros2": 8000.0}
    assert all(e["purpose"] for e in entries.values())
    typo = run_cli("filters", "ScanShadowFilterz")
    assert typo.exit_code == 2
    assert typo.stderr == (
        "scanbatch: error: no filter type is called 'ScanShadowFilterz'; "
        "did you mean laser_filters/ScanShadowsFilter?\n"
    )


def test_check_prints_the_parameters_each_filter_runs_with(tmp_path, run_cli):
    good = tmp_path / "good.yaml"
    good.write_text("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 3}}\n")
    result = run_cli("check", good)
    assert result.exit_code == 0 and result.stderr == ""
    assert result.stdout == (
        f"{good}: ok, 1 filters, read as ros1\n"
        "  r: laser_filters/LaserScanRangeFilter\n"
        "    lower_threshold: 0.0  (default)\n"
        "    upper_threshold: 3.0\n"
        "    use_message_range_limits: false  (default)\n"
        "    lower_replacement_value: 0.0  (default; ROS 2's is .nan)\n"
        "    upper_replacement_value: 100000.0  (default; ROS 2's is .nan)\n"
    )
    ros2 = run_cli("check", good, "--compat", "ros2")  # ROS 2 declares upper_threshold a double
    assert ros2.exit_code == 2 and "'upper_threshold' must be a double in a ROS 2 chain" in ros2.stderr
    good.write_text(good.read_text().replace("3}", "3.0}"))
    ros2 = run_cli("check", good, "--compat", "ros2")
    assert ros2.exit_code == 0 and "read as ros2" in ros2.stdout
    assert "    lower_replacement_value: .nan  (default; Noetic's is 0.0)\n" in ros2.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: x}}\n")
    result = run_cli("check", bad)
    assert (
        result.exit_code == 2 and f"{bad}:1: filter 'r': parameter 'upper_threshold' must be a number" in result.stderr
    )


def test_check_shows_structured_parameters_disabled_filters_and_the_node(tmp_path, run_cli):
    chain = tmp_path / "c.yaml"
    chain.write_text(
        "/robot1/laser_filter:\n"
        "  ros__parameters:\n"
        "    filter1:\n"
        "      name: mask\n"
        "      type: laser_filters/LaserScanMaskFilter\n"
        "      params: {masks: {laser: [100.0, 101.0]}}\n"
        "    filter2:\n"
        "      name: speckle\n"
        "      type: laser_filters/LaserScanSpeckleFilter\n"
        "      enabled: false\n"
        "      params: {filter_type: 0, max_range: 2.0, max_range_difference: 0.1, filter_window: 3}\n"
    )
    result = run_cli("check", chain)
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines() == [
        f"{chain}: ok, 2 filters, read as ros2, node /robot1/laser_filter",
        "  mask: laser_filters/LaserScanMaskFilter",
        "    masks: {laser: [100.0, 101.0]}",
        "    replacement_value: .nan  (default)",
        "  speckle: laser_filters/LaserScanSpeckleFilter (disabled)",
        "    filter_type: 0",
        "    max_range: 2.0",
        "    max_range_difference: 0.1",
        "    filter_window: 3",
    ]
