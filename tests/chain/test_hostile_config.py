"""Hostile chain files, metadata.yaml and options (issue 12 items 6, 7 and 12): one line and the right exit code,
never ``internal error``, and bounded memory and time."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from hostile import run_limited
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

LAUGHS = "".join(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]\n" for i in range(1, 9))
LAUGHS = "l0: &l0 [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n" + LAUGHS  # 10^9 values from 650 bytes
FILTERS = {
    "float": "{name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: *l8}}",
    "mask": "{name: m, type: laser_filters/LaserScanMaskFilter, params: {masks: {laser: *l8}}}",
    "polygon": "{name: p, type: laser_filters/LaserScanPolygonFilter, params: {polygon: *l8, polygon_frame: base}}",
}


def _one_line(result) -> str:
    assert "internal error" not in result.stderr and "Traceback" not in result.output, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("scanbatch: error: "), result.stderr
    return lines[0]


@pytest.mark.parametrize("where", FILTERS)
def test_a_billion_laughs_chain_is_refused_at_once(tmp_path, where):
    """650 bytes: 2.1 GB then MemoryError (float), a traceback (mask), a 522 MB 'one line' (polygon)."""
    chain = tmp_path / "laughs.yaml"
    chain.write_text(LAUGHS + f"scan_filter_chain:\n- {FILTERS[where]}\n")
    assert len(chain.read_bytes()) < 700
    code, stderr, _ = run_limited(["check", chain], limit_mb=400, timeout=30)
    assert code == 2, stderr
    assert stderr.count("\n") == 1 and "its aliases expand to more than 10000 values" in stderr, stderr


def test_a_few_aliases_as_ros1_chains_use_them_still_load(tmp_path, run_cli):
    chain = tmp_path / "shared.yaml"
    chain.write_text(
        "limits: &limits {lower_threshold: 0.1, upper_threshold: 4.0}\n"
        "scan_filter_chain:\n"
        "- {name: a, type: laser_filters/LaserScanRangeFilter, params: *limits}\n"
        "- {name: b, type: laser_filters/LaserScanRangeFilter, params: {<<: *limits}}\n"
    )
    result = run_cli("check", chain)
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    "text, message",
    [
        ("a: &a [1, *a]\n", "an alias refers to a value that holds it"),
        ("a: &a {b: [*a]}\n", "an alias refers to a value that holds it"),
        ("scan_filter_chain: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than 100 levels deep"),
        ("scan_filter_chain:\n  ? [1, 2]\n  : x\n", "a list used as a key"),
        ("scan_filter_chain:\n  ? {a: 1}\n  : x\n", "a mapping used as a key"),
        (
            "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: "
            + "9" * 5000
            + "}}\n",
            "an integer of 5000 digits, too long to read",
        ),
    ],
    ids=["recursive alias", "recursive mapping", "5000 deep", "list key", "mapping key", "5000 digits"],
)
def test_yaml_python_would_choke_on_is_one_line(tmp_path, run_cli, text, message):
    chain = tmp_path / "chain.yaml"
    chain.write_text(text)
    result = run_cli("check", chain)
    assert result.exit_code == 2
    assert message in _one_line(result)


def test_a_huge_chain_file_or_a_device_is_refused_unread(tmp_path):
    """A 100 MB chain file peaked at 1 GB; `check /dev/zero` at 1.8 GB."""
    chain = tmp_path / "huge.yaml"
    chain.write_text("scan_filter_chain: []\n# " + "x" * (2 << 20) + "\n")
    for path in (chain, "/dev/zero"):
        code, stderr, _ = run_limited(["check", path], limit_mb=400, timeout=30)
        assert code == 2 and "cannot read chain file: larger than 1 MiB" in stderr, stderr


@pytest.mark.parametrize(
    "filter_type, params, message",
    [
        ("LaserScanBinningFilter", "num_bins: 3000000", "'num_bins' must be between 1 and 1048576"),
        ("ScanShadowsFilter", "min_angle: 10, max_angle: 170, window: 2000000000", "window 2000000000 is more than"),
        (
            "LaserMedianFilter",
            "internal_filter: [{name: m, type: filters/MultiChannelMedianFilterFloat, "
            "params: {number_of_observations: 2000000000}}]",
            "'number_of_observations' must be between 1 and 1000",
        ),
    ],
    ids=["bins", "shadow window", "observations"],
)
def test_parameters_whose_cost_exceeds_the_memory_bound_are_refused(tmp_path, run_cli, filter_type, params, message):
    """`check` accepted these, and the run then asked for gigabytes (11.7 GB for 3e6 bins) or ran for minutes."""
    chain = tmp_path / "chain.yaml"
    chain.write_text(f"scan_filter_chain:\n- {{name: f, type: laser_filters/{filter_type}, params: {{{params}}}}}\n")
    result = run_cli("check", chain)
    assert result.exit_code == 2
    assert message in _one_line(result)


@pytest.mark.parametrize(
    "filter_type, params",
    [
        ("LaserScanMedianSpatialFilter", "window_size: 2000000000"),
        ("ScanShadowsFilter", "min_angle: 10, max_angle: 170, window: 1, neighbors: 2000000000"),
        (
            "LaserScanSpeckleFilter",
            "filter_type: 1, max_range: 2.0, max_range_difference: 0.1, filter_window: 2000000000",
        ),
    ],
    ids=["spatial median", "shadow neighbours", "speckle"],
)
def test_windows_wider_than_the_scan_cost_no_more_than_the_scan(tmp_path, filter_type, params):
    """Windows that reach past the scan's ends are cut there, as in the C++; they allocated gigabytes."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(40, beams=300)))
    chain = tmp_path / "chain.yaml"
    chain.write_text(f"scan_filter_chain:\n- {{name: f, type: laser_filters/{filter_type}, params: {{{params}}}}}\n")
    code, stderr, _ = run_limited(["filter", source, tmp_path / "out.mcap", "--chain", chain, "-q"], limit_mb=600)
    assert code == 0, stderr
    assert sum(m.topic == "/scan_filtered" for m in read_back(tmp_path / "out.mcap")) in (0, 40)


def test_tf_wait_nan_is_refused_and_inf_waits_to_the_end(tmp_path, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(10, beams=100)))
    chain = tmp_path / "box.yaml"
    chain.write_text(
        "scan_filter_chain:\n- {name: b, type: laser_filters/LaserScanBoxFilter, params: {box_frame: base_link, "
        "min_x: -1, max_x: 1, min_y: -1, max_y: 1, min_z: -1, max_z: 1}}\n"
    )
    args = ["filter", source, tmp_path / "out.mcap", "--chain", chain, "--static-transform", "base_link", "laser"]
    args += ["0", "0", "0", "0", "0", "0"]
    result = run_cli(*args, "--tf-wait", "nan")
    assert result.exit_code == 2 and "--tf-wait nan" in _one_line(result)
    result = run_cli(*args, "--tf-wait", "inf")
    assert result.exit_code == 0, result.output
    assert sum(m.topic == "/scan_filtered" for m in read_back(tmp_path / "out.mcap")) == 10


@pytest.mark.parametrize("command", [["info", "IN"], ["filters"], ["filter", "IN", "-", "--chain", "CHAIN"]])
def test_a_closed_stdout_is_a_clear_error(tmp_path, command):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(3, beams=50)))
    chain = tmp_path / "chain.yaml"
    chain.write_text("scan_filter_chain: []\n")
    args = [{"IN": str(source), "CHAIN": str(chain)}.get(a, a) for a in command]
    done = subprocess.run(
        [sys.executable, "-m", "scanbatch", *args], preexec_fn=lambda: os.close(1), capture_output=False,
        stderr=subprocess.PIPE, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert b"standard output is closed" in done.stderr and done.stderr.count(b"\n") == 1


# -- metadata.yaml ------------------------------------------------------------------------------------------


def _bag(tmp_path):
    return write_recording(tmp_path / "bag", "rosbag2", "sqlite3", scans_from_batch(simulate_scans(5, beams=50)))


def _with_metadata(bag, edit) -> None:
    path = bag / "metadata.yaml"
    path.write_bytes(edit(path.read_bytes()))


@pytest.mark.parametrize(
    "edit, warning",
    [
        (
            lambda text: LAUGHS.encode() + text.replace(b"custom_data: null", b"custom_data: {a: *l8}"),
            "its aliases expand to more than 10000 values",
        ),
        (lambda text: text.replace(b"custom_data: null", b"custom_data: a string"), "custom_data is a str"),
        (lambda text: text.replace(b"custom_data: null", b"custom_data: [a, b]"), "custom_data is a list"),
        (lambda text: text.replace(b"ros_distro: rosbags", b"ros_distro: \xff\xfe"), "not UTF-8"),
    ],
    ids=["billion laughs", "custom_data string", "custom_data list", "not UTF-8"],
)
def test_a_hostile_metadata_yaml_is_read_around(tmp_path, edit, warning):
    """A billion laughs in custom_data ran 80 s and wrote a 56 MB metadata.yaml (10^7), or ran on (10^8); a string
    or a list as custom_data, or bytes that are not UTF-8, ended in internal error. The messages are all in the
    bag's database: it is read, with a word on what was not."""
    bag = _bag(tmp_path)
    assert b"custom_data: null" in (bag / "metadata.yaml").read_bytes()
    originals = len(read_back(bag))
    _with_metadata(bag, edit)
    output = tmp_path / "out"
    code, stderr, _ = run_limited(["filter", bag, output, "--chain", _chain(tmp_path)], limit_mb=600, timeout=60)
    assert code == 0, stderr
    assert warning in stderr and "internal error" not in stderr, stderr
    assert len([m for m in read_back(output) if m.topic != "/scan_filtered"]) == originals
    assert (output / "metadata.yaml").stat().st_size < 10_000


def _chain(tmp_path):
    chain = tmp_path / "chain.yaml"
    chain.write_text("scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {}}\n")
    return chain
