"""Scans that are odd but legal, through the whole benchmark chain: handled as laser_filters would, never a crash."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recordings import Scan, decode_scan, read_back, write_recording

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError

BENCH_CHAIN = Path(__file__).parents[2] / "bench" / "chain.yaml"
INF, NAN = math.inf, math.nan


def _scan(n: int, **fields) -> Scan:
    values = {"ranges": [1.0 + 0.01 * i for i in range(n)], "intensities": [100.0] * n, "angle_increment": 0.01}
    values.update(fields)
    return Scan(**values)


ODD = [
    _scan(0),  # no beams at all
    _scan(1),
    _scan(12, intensities=[]),  # no intensities
    _scan(12, intensities=[5.0, 6.0]),  # fewer intensities than ranges
    _scan(12, intensities=[1.0] * 20),  # more intensities than ranges
    _scan(12, angle_increment=0.0),
    _scan(12, angle_increment=-0.01, angle_min=1.0, angle_max=0.89),  # clockwise
    _scan(12, angle_increment=NAN),
    _scan(12, range_min=NAN, range_max=INF),
    _scan(12, time_increment=INF, scan_time=NAN),
    _scan(12, ranges=[NAN] * 12),
    _scan(12, ranges=[INF, -INF, 0.0, -1.0, 1e38, -0.0, 5e-45, NAN, 1.0, 2.0, 3.0, 4.0]),
    _scan(30, frame_id="other_laser"),  # beam count and frame change mid-topic
    _scan(12, sec=100, nsec=0),  # a duplicate stamp (and log time) of the next
    _scan(12, sec=100, nsec=0),
]


@pytest.mark.parametrize("family,detail,name", [("mcap", "cdr", "odd.mcap"), ("rosbag1", "none", "odd.bag")])
def test_odd_scans_through_the_benchmark_chain(family, detail, name, tmp_path, run_cli):
    # log times deliberately out of order for the last few messages
    log_times = [10**9 + k * 10**6 for k in range(len(ODD))]
    log_times[-3], log_times[-4] = log_times[-4], log_times[-3]
    log_times[-1] = log_times[-2]
    source = write_recording(tmp_path / name, family, detail, ODD, log_times=log_times)
    output = tmp_path / f"out{Path(name).suffix}"
    result = run_cli("filter", source, output, "--chain", BENCH_CHAIN, "--json")
    assert result.exit_code == 0, result.output
    topic = json.loads(result.stdout)["topics"][0]
    assert topic["scans_in"] == len(ODD)
    # speckle fails scans of <= filter_window + 1 beams (0 and 1 beams here): no output for those, as in C++
    assert topic["scans_dropped"] == 2 and topic["scans_out"] == len(ODD) - 2
    filtered = [
        decode_scan(m.data, "ros1" if family == "rosbag1" else "cdr")
        for m in read_back(output)
        if m.topic == "/scan_filtered"
    ]
    assert sorted(len(s.ranges) for s in filtered) == sorted(len(s.ranges) for s in ODD if len(s.ranges) > 3)
    assert {s.header.frame_id for s in filtered} == {"laser", "other_laser"}
    originals = sorted((m.log_time, m.data) for m in read_back(source))
    assert sorted((m.log_time, m.data) for m in read_back(output) if m.topic != "/scan_filtered") == originals


yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=8))
yaml_values = st.recursive(
    yaml_scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=4),
    max_leaves=12,
)
names = st.sampled_from(
    [
        "laser_filters/LaserScanRangeFilter",
        "laser_filters/ScanShadowsFilter",
        "laser_filters/LaserScanSpeckleFilter",
        "laser_filters/LaserScanMaskFilter",
        "laser_filters/LaserScanBoxFilter",
        "laser_filters/LaserScanPolygonFilter",
        "laser_filters/LaserArrayFilter",
        "laser_filters/LaserScanAngularBoundsFilterInPlace",
        "laser_filters/Nope",
        "x",
    ]
)
params = st.sampled_from(
    [
        "lower_threshold",
        "upper_threshold",
        "window",
        "neighbors",
        "min_angle",
        "masks",
        "polygon",
        "polygon_frame",
        "filter_window",
        "range_filter_chain",
        "intervals",
        "x",
    ]
)
entries = st.fixed_dictionaries(
    {"name": st.text(min_size=1, max_size=5), "type": names},
    optional={"params": st.dictionaries(params, yaml_values, max_size=4), "enabled": yaml_scalars},
)


@settings(max_examples=300, deadline=None)
@given(chain=st.one_of(st.lists(entries, max_size=3), yaml_values))
def test_chain_loader_fuzz_only_raises_scanbatch_errors(chain):
    """Whatever structure a YAML chain has, configuring it works or fails with one clear ScanbatchError."""
    import yaml

    text = yaml.safe_dump({"scan_filter_chain": chain} if isinstance(chain, list) else chain)
    try:
        FilterChain(parse_chain(text, "fuzz.yaml"))
    except ScanbatchError as err:
        assert str(err) and "\n" not in str(err)


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=200))
def test_chain_text_fuzz(text):
    try:
        FilterChain(parse_chain(text, "fuzz.yaml"))
    except ScanbatchError as err:
        assert str(err)
