"""LaserArrayFilter: against a plain-Python transcription of the C++ (ros/filters + laser_filters), and the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from recordings import Scan, decode_scan, read_back, write_recording
from temporal_cases import mismatches, oracle_run, random_sequence, run_chain, same
from temporal_oracle import ArrayFilter

MEDIAN, MEAN = "MultiChannelMedianFilterFloat", "MultiChannelMeanFilterFloat"


def nested(config: list[tuple[str, int]], prefix: str = "filters/") -> list[dict]:
    return [
        {"name": f"f{i}", "type": prefix + kind, "params": {"number_of_observations": n}}
        for i, (kind, n) in enumerate(config)
    ]


def array_yaml(ranges=None, intensities=None, prefix: str = "filters/") -> str:
    params = {}
    if ranges is not None:
        params["range_filter_chain"] = nested(ranges, prefix)
    if intensities is not None:
        params["intensity_filter_chain"] = nested(intensities, prefix)
    return yaml.safe_dump(
        {"scan_filter_chain": [{"name": "arr", "type": "laser_filters/LaserArrayFilter", "params": params}]}
    )


CONFIGS = [
    [(MEDIAN, 3)],
    [(MEDIAN, 5)],
    [(MEDIAN, 4)],
    [(MEDIAN, 2)],
    [(MEDIAN, 1)],
    [(MEDIAN, 7)],
    [(MEAN, 3)],
    [(MEAN, 1)],
    [(MEDIAN, 3), (MEAN, 2)],
    [(MEAN, 2), (MEDIAN, 3), (MEDIAN, 2)],
    [],
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: "+".join(f"{k[12:16]}{n}" for k, n in c) or "empty")
def test_matches_the_cpp_transcription(config):
    rng = np.random.default_rng(len(config) * 100 + sum(n for _, n in config))
    scans = random_sequence(rng, [(12, 9, 9), (3, 9, 0), (9, 9, 9), (4, 6, 6), (1, 9, 9), (7, 9, 4), (6, 9, 9)])
    want = oracle_run(ArrayFilter(config, config[::-1]), scans)
    text = array_yaml(config, config[::-1])
    for batch_size in (1, 4, 1000):
        problems = mismatches(run_chain(text, scans, batch_size), want)
        assert not problems, f"batch size {batch_size}: " + "\n".join(problems[:5])


def test_median_of_three_by_hand():
    scans = [
        (np.array([1, 5, np.nan], np.float32), np.array([10, 20, 30], np.float32)),
        (np.array([3, 4, 1], np.float32), np.array([30, 10, 30], np.float32)),
        (np.array([2, 6, 2], np.float32), np.array([20, 30, 10], np.float32)),
        (np.array([9, 9, 9], np.float32), np.array([0, 0, 0], np.float32)),
    ]
    out = run_chain(array_yaml([(MEDIAN, 3)], [(MEDIAN, 3)]), scans, 2)
    # 1st: a window of one; 2nd: the lower of two (kth_smallest with k = 0); then true medians.
    # Beam 2 has a NaN in its window, which compares false: kth_smallest([nan, 1]) is 1, ([nan, 1, 2]) is 2.
    assert same(out[0][0], [1, 5, np.nan]) and same(out[1][0], [1, 4, 1])
    assert same(out[2][0], [2, 5, 2]) and same(out[3][0], [3, 6, 2])
    assert same(out[2][1], [20, 20, 30]) and same(out[3][1], [20, 10, 10])


def test_mean_accumulates_in_float32():
    big, small = np.float32(16777216.0), np.float32(1.0)  # 2**24: + 1 is lost in float32, not in double
    scans = [(np.array([big], np.float32), np.zeros(0, np.float32)), (np.array([small], np.float32), np.zeros(0))]
    scans += [(np.array([small], np.float32), np.zeros(0, np.float32))]
    out = run_chain(array_yaml([(MEAN, 3)]), [(r, np.asarray(i, np.float32)) for r, i in scans], 1000)
    assert out[2][0][0] == np.float32((big + small + small) / np.float32(3))  # == 2**24 / 3 in float32
    assert out[2][0][0] != np.float32((16777216.0 + 2.0) / 3.0)


def test_mean_of_negative_zeros_is_positive_zero():
    scans = [(np.array([-0.0], np.float32), np.zeros(0, np.float32))] * 2
    out = run_chain(array_yaml([(MEAN, 2)]), scans, 1)
    assert not np.signbit(out[1][0][0])  # data_out = 0, then += -0.0: +0.0


def test_beam_count_change_drops_history():
    scans = [(np.full(4, v, np.float32), np.zeros(4, np.float32)) for v in (1, 2, 3)]
    scans += [(np.full(3, 7, np.float32), np.zeros(3, np.float32))]
    scans += [(np.full(4, v, np.float32), np.zeros(4, np.float32)) for v in (10, 20)]
    out = run_chain(array_yaml([(MEDIAN, 3)], [(MEDIAN, 3)]), scans, 1000)
    assert [float(r[0]) for r, _ in out] == [1, 1, 2, 7, 10, 10]  # after each resize: a window of one


def test_intensities_of_another_length_pass_unchanged_and_skip_the_history():
    beams = 3
    scans = [(np.full(beams, 1, np.float32), np.full(beams, v, np.float32)) for v in (100, 200)]
    scans += [(np.full(beams, 1, np.float32), np.zeros(0, np.float32))]  # no intensities
    scans += [(np.full(beams, 1, np.float32), np.array([5, 6], np.float32))]  # too few
    scans += [(np.full(beams, 1, np.float32), np.full(beams, 300, np.float32))]
    out = run_chain(array_yaml([(MEDIAN, 3)], [(MEDIAN, 3)]), scans, 1000)
    assert same(out[2][1], []) and same(out[3][1], [5, 6])
    assert same(out[4][1], [200] * beams)  # median of 100, 200, 300: the mismatched scans did not enter


@pytest.mark.parametrize("which", ["ranges", "intensities"])
def test_one_chain_only_runs_that_chain(which):
    """The C++ crashes here (it dereferences the missing chain); the other field passes through."""
    config = [(MEDIAN, 3)]
    rng = np.random.default_rng(3)
    scans = random_sequence(rng, [(10, 5, 5)])
    text = array_yaml(config, None) if which == "ranges" else array_yaml(None, config)
    want = oracle_run(ArrayFilter(config, None) if which == "ranges" else ArrayFilter(None, config), scans)
    assert not mismatches(run_chain(text, scans, 3), want)
    for (r, i), (gr, gi) in zip(scans, run_chain(text, scans, 3)):
        assert same(gi, i) if which == "ranges" else same(gr, r)


def test_ros2_layout_and_laser_filters_prefix_and_unused():
    text = """
scan_to_scan_filter_chain:
  ros__parameters:
    filter1:
      type: laser_filters/LaserArrayFilter
      name: median
      params:
        range_filter_chain:
          filter1: {name: median, type: laser_filters/MultiChannelMedianFilterFloat,
                    params: {number_of_observations: 3, unused: 10}}
        intensity_filter_chain:
          filter2: {name: mean, type: MultiChannelMeanFilterFloat, params: {number_of_observations: 2}}
          filter1: {name: median, type: filters/MultiChannelMedianFilterFloat, params: {number_of_observations: 3}}
"""
    rng = np.random.default_rng(4)
    scans = random_sequence(rng, [(8, 6, 6)])
    want = oracle_run(ArrayFilter([(MEDIAN, 3)], [(MEDIAN, 3), (MEAN, 2)]), scans)
    assert not mismatches(run_chain(text, scans, 5), want)


def test_ros2_without_chains_passes_scans_through():
    text = "n:\n  ros__parameters:\n    filter1: {name: arr, type: laser_filters/LaserArrayFilter, params: {}}\n"
    scans = random_sequence(np.random.default_rng(5), [(3, 4, 4)])
    for (r, i), (gr, gi) in zip(scans, run_chain(text, scans, 2)):
        assert same(gr, r) and same(gi, i)


def test_a_disabled_nested_filter_is_skipped():
    chain = nested([(MEDIAN, 3), (MEAN, 5)])
    chain[1]["enabled"] = False
    text = yaml.safe_dump(
        {"c": [{"name": "arr", "type": "laser_filters/LaserArrayFilter", "params": {"range_filter_chain": chain}}]}
    )
    scans = random_sequence(np.random.default_rng(6), [(6, 4, 0)])
    assert not mismatches(run_chain(text, scans, 2), oracle_run(ArrayFilter([(MEDIAN, 3)], None), scans))


BAD = [
    ({}, "needs range_filter_chain or intensity_filter_chain"),
    ({"range_filter_chain": [{"name": "m", "type": "filters/MultiChannelMedianFilterFloat"}]}, "needs parameter"),
    ({"range_filter_chain": nested([(MEDIAN, 0)])}, "must be between 1 and 1000"),
    ({"range_filter_chain": nested([(MEAN, -2)])}, "must be between 1 and 1000"),
    ({"range_filter_chain": nested([(MEDIAN, 1001)])}, "must be between 1 and 1000, not 1001"),
    ({"range_filter_chain": [{"name": "m", "type": "filters/MultiChannelMedianFilterFloat",
                              "params": {"number_of_observations": 3.0}}]}, "integer"),
    ({"range_filter_chain": nested([("MultiChannelMedianFilterDouble", 3)])}, "not a multi-channel float filter"),
    ({"range_filter_chain": nested([("MultiChannelTransferFunctionFilterDouble", 3)])}, "float chain loads only"),
    ({"range_filter_chain": nested([("MultiChannelMedianFilterFlaot", 3)])}, "did you mean"),
    ({"range_filter_chain": nested([(MEDIAN, 3), (MEAN, 2)]) + nested([(MEDIAN, 3)])}, "two filters named 'f0'"),
    ({"range_filter_chain": "median"}, "must be a list of filters"),
    ({"range_filter_chain": None}, "not null"),
    ({"range_filter_chain": [{"name": "m", "type": "filters/MultiChannelMedianFilterFloat",
                              "params": {"number_of_observations": 3, "windw": 2}}]}, "no parameter 'windw'"),
]  # fmt: skip


@pytest.mark.parametrize(("params", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_configurations_are_refused_with_the_filter_and_line(params, message, tmp_path, run_cli):
    chain = tmp_path / "chain.yaml"
    chain.write_text(yaml.safe_dump({"scan_filter_chain": [{"name": "arr", "type": "laser_filters/LaserArrayFilter",
                                                            "params": params}]}))  # fmt: skip
    result = run_cli("check", chain)
    assert result.exit_code == 2, result.output
    line = result.stderr.strip()
    assert "\n" not in line and message in line and "'arr'" in line and f"{chain}:" in line, line


def test_nested_errors_name_the_nested_line(tmp_path, run_cli):
    chain = tmp_path / "chain.yaml"
    chain.write_text(
        "scan_filter_chain:\n- name: arr\n  type: laser_filters/LaserArrayFilter\n  params:\n"
        "    range_filter_chain:\n    - name: m\n      type: filters/MultiChannelMedianFilterFloat\n"
    )
    result = run_cli("check", chain)
    assert result.exit_code == 2
    assert f"{chain}:5:" in result.stderr and "line 6: filter 'm'" in result.stderr, result.stderr


def _recording(path, scans):
    """scans on /scan of a ROS1-encoded MCAP (so header.seq is kept), log times in order."""
    items = [
        Scan(ranges=r.tolist(), intensities=i.tolist(), sec=100 + t, seq=t, angle_increment=0.1)
        for t, (r, i) in enumerate(scans)
    ]
    return write_recording(path, "mcap", "ros1", items)


def test_cli_output_does_not_depend_on_the_batch_size(tmp_path, run_cli):
    rng = np.random.default_rng(7)
    scans = random_sequence(rng, [(30, 16, 16), (5, 16, 0), (20, 16, 16), (10, 12, 12), (25, 16, 16)])
    source = _recording(tmp_path / "in.mcap", scans)
    config = [(MEDIAN, 5)]
    chain = tmp_path / "chain.yaml"
    chain.write_text(array_yaml(config, [(MEAN, 3), (MEDIAN, 3)]))
    outputs = []
    for size in (1, 7, 1000):
        out = tmp_path / f"out{size}.mcap"
        result = run_cli("filter", source, out, "--chain", chain, "--batch-size", size, "--quiet")
        assert result.exit_code == 0, result.output
        # Every message, byte for byte. (The file itself interleaves the filtered scans with the other
        # messages where each batch is flushed, so its layout follows the batch size.)
        outputs.append(sorted((m.topic, m.log_time, m.data) for m in read_back(out)))
    assert outputs[0] == outputs[1] == outputs[2]
    assert len([m for m in outputs[0] if m[0] == "/scan_filtered"]) == len(scans)
    got = [
        (np.asarray(m.ranges), np.asarray(m.intensities))
        for m in (decode_scan(s.data, "ros1") for s in read_back(tmp_path / "out1.mcap") if s.topic == "/scan_filtered")
    ]
    assert not mismatches(got, oracle_run(ArrayFilter(config, [(MEAN, 3), (MEDIAN, 3)]), scans))


@pytest.mark.parametrize("size", [9, 16, 33, 40])
def test_long_windows(size):
    """Windows past the dense pattern table (9, 16) and past the sorting network (33, 40)."""
    rng = np.random.default_rng(size)
    scans = random_sequence(rng, [(size + 8, 5, 5)])
    config = [(MEDIAN, size)]
    want = oracle_run(ArrayFilter(config, config), scans)
    for batch_size in (3, 1000):
        assert not mismatches(run_chain(array_yaml(config, config), scans, batch_size), want)


def _floats(values) -> np.ndarray:
    return np.array([float(v) for v in values], np.float32)


@pytest.mark.parametrize("name", ["array_mean3", "array_median3_resize", "array_median5", "array_median5_with_nan_inf",
                                  "median_legacy_3"])  # fmt: skip
@pytest.mark.parametrize("batch_size", [1, 3])
def test_parity_vectors_in_small_batches(name, batch_size):
    """The C++ vectors (test_parity.py runs them in one batch), bit for bit, in batches of 1 and 3."""
    import json

    from conftest import PARITY

    case = json.loads((PARITY / f"{name}.json").read_text())
    scans = [(_floats(s["ranges"]), _floats(s["intensities"])) for s in case["inputs"]]
    got = run_chain(case["chain_yaml"], scans, batch_size)
    want = [(_floats(o["scan"]["ranges"]), _floats(o["scan"]["intensities"])) for o in case["outputs"]]
    assert all(o["ok"] for o in case["outputs"])
    assert not mismatches(got, want)


def test_scans_without_beams_and_with_one():
    empty, one = np.zeros(0, np.float32), np.ones(1, np.float32)
    scans = [(empty, empty)] * 3 + [(one, one), (one * 3, one * 5), (empty, empty), (one * 2, empty)]
    config = [(MEDIAN, 3)]
    want = oracle_run(ArrayFilter(config, [(MEAN, 2)]), scans)
    for batch_size in (1, 2, 1000):
        assert not mismatches(run_chain(array_yaml(config, [(MEAN, 2)]), scans, batch_size), want)
