"""load_chain and Chain.apply: the filters a Python caller runs on batches, as the command line runs them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from recordings import Scan, decode_scan, read_back, write_recording

import scanbatch
from scanbatch.simulate import simulate_scans

RANGE = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 8.0, lower_replacement_value: .nan, upper_replacement_value: .nan}
"""
MEDIAN = """scan_filter_chain:
- name: median
  type: laser_filters/LaserArrayFilter
  params:
    range_filter_chain:
    - {name: m, type: filters/MultiChannelMedianFilterFloat, params: {number_of_observations: 5}}
"""
FOOTPRINT = """scan_filter_chain:
- name: body
  type: laser_filters/LaserScanFootprintFilter
  params: {inscribed_radius: 0.5}
"""
CUT = """scan_filter_chain:
- name: cut
  type: laser_filters/LaserScanAngularBoundsFilter
  params: {lower_angle: -0.5, upper_angle: 0.5}
"""


def test_a_chain_from_a_file_or_its_text(tmp_path):
    path = tmp_path / "range.yaml"
    path.write_text(RANGE)
    for source in (path, str(path), RANGE):
        chain = scanbatch.load_chain(source)
        assert chain.names == ["range"] and chain.flavour == "ros1" and not chain.needs_transforms
    assert scanbatch.load_chain(RANGE, flavour="ros2").flavour == "ros2"
    with pytest.raises(scanbatch.ScanbatchError, match="chain file not found"):
        scanbatch.load_chain(tmp_path / "none.yaml")
    with pytest.raises(scanbatch.ScanbatchError, match=r"<chain text>:2: .*unknown type"):
        scanbatch.load_chain(RANGE.replace("LaserScanRangeFilter", "LaserScanRangeFiltre"))


def test_apply_says_what_passed_and_what_each_filter_did():
    batch = simulate_scans(64, 360, seed=3)
    chain = scanbatch.load_chain(RANGE)
    out = chain.apply(batch)
    with np.errstate(invalid="ignore"):
        expected = np.where((batch.ranges > 0.5) & (batch.ranges < 8.0), batch.ranges, np.float32(np.nan))
    assert out.passed.all() and np.array_equal(out.batch.ranges, expected, equal_nan=True)
    assert out.batch.index.tolist() == list(range(64))
    (stats,) = out.stats
    changed = int(np.count_nonzero(expected.view(np.uint32) != batch.ranges.view(np.uint32)))
    assert stats.scans == 64 and stats.beams_changed == changed
    again = chain.apply(batch)
    assert again.stats[0].scans == 64 and chain.stats[0].scans == 128  # per call, and over every call
    unchanged = simulate_scans(64, 360, seed=3).ranges
    assert np.array_equal(batch.ranges, unchanged, equal_nan=True)  # the input is left as it was


def test_stateful_filters_keep_their_history_across_calls():
    batch = simulate_scans(40, 90, seed=5)
    whole = scanbatch.load_chain(MEDIAN).apply(batch).batch
    chain = scanbatch.load_chain(MEDIAN)
    parts = [chain.apply(batch.select(slice(k, k + 7))).batch for k in range(0, 40, 7)]
    assert np.array_equal(np.concatenate([p.ranges for p in parts]), whole.ranges, equal_nan=True)


def test_runs_of_different_beam_counts_are_kept_apart():
    batch = simulate_scans(6, 200, seed=1)
    batch.angle_min[3:] += np.float32(0.0123)  # cut elsewhere: another beam count from scan 3 on
    out = scanbatch.load_chain(CUT).apply(batch)
    assert len(out.runs) == 2 and out.passed.all()
    with pytest.raises(scanbatch.ScanbatchError, match="different beam counts"):
        out.batch  # noqa: B018


def _footprint_recording(tmp_path):
    scans = [
        Scan([0.25, 0.4, 1.0, 0.6, 0.3], angle_min=-1.5707964, angle_increment=0.7853982, sec=100 + k) for k in range(4)
    ]
    laser = {"parent": "base_link", "child": "laser", "x": 0.2, "y": 0.0, "z": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0}
    laser |= {"qw": 1.0, "stamp_sec": 100, "stamp_nsec": 0, "static": True}
    return write_recording(tmp_path / "tf.mcap", "mcap", "cdr", scans, transforms=[laser])


def test_frame_aware_filters_with_the_recordings_transforms_as_the_command_line(tmp_path, run_cli):
    source = _footprint_recording(tmp_path)
    chain_file = tmp_path / "foot.yaml"
    chain_file.write_text(FOOTPRINT)
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain_file, "-q")
    assert result.exit_code == 0, result.output
    written = [m for m in read_back(tmp_path / "out.mcap") if m.topic == "/scan_filtered"]
    cli_ranges = [decode_scan(m.data, "cdr").ranges.tolist() for m in written]
    with scanbatch.open(source) as rec:
        (batch,) = rec.scans("/scan")
        chain = scanbatch.load_chain(chain_file)
        assert chain.needs_transforms
        out = chain.apply(batch, rec.transforms())
        assert np.array_equal(out.batch.ranges, np.array(cli_ranges, np.float32), equal_nan=True)
        assert np.isnan(out.batch.ranges).any()
        no_tf = scanbatch.load_chain(chain_file).apply(batch)  # no transform: every scan fails, as in the C++
        assert not no_tf.passed.any() and len(no_tf.batch) == 0
        static = scanbatch.static_transforms(("base_link", "laser", 0.2, 0.0, 0.0, 0.0, 0.0, 0.0))
        given = scanbatch.load_chain(chain_file).apply(batch, static)
        assert np.array_equal(given.batch.ranges, out.batch.ranges, equal_nan=True)
    with pytest.raises(scanbatch.ScanbatchError, match="two different frame names"):
        scanbatch.static_transforms(("laser", "laser", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def test_chain_warnings_are_kept_on_the_chain():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # kept, not raised
        chain = scanbatch.load_chain("scan_filter_chain: []\n")
    assert chain.warnings == ["<chain text>: the chain holds no filter: every scan would be written unchanged"]
