"""LaserMedianFilter (the deprecated temporal median): one internal_filter chain over ranges and intensities."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from temporal_cases import mismatches, oracle_run, random_sequence, run_chain, same
from temporal_oracle import ArrayFilter

MEDIAN, MEAN = "MultiChannelMedianFilterFloat", "MultiChannelMeanFilterFloat"


def median_yaml(config: list[tuple[str, int]]) -> str:
    chain = [
        {"name": f"f{i}", "type": "filters/" + kind, "params": {"number_of_observations": n}}
        for i, (kind, n) in enumerate(config)
    ]
    filt = {"name": "med", "type": "laser_filters/LaserMedianFilter", "params": {"internal_filter": chain}}
    return yaml.safe_dump({"scan_filter_chain": [filt]})


@pytest.mark.parametrize("config", [[(MEDIAN, 3)], [(MEDIAN, 5)], [(MEAN, 4), (MEDIAN, 3)]], ids=str)
def test_matches_the_cpp_transcription(config):
    rng = np.random.default_rng(11)
    scans = random_sequence(rng, [(15, 7, 7), (4, 7, 2), (8, 7, 7), (5, 3, 3), (6, 7, 7)])
    want = oracle_run(ArrayFilter(config, config), scans)  # LaserMedianFilter::update is the same code
    for batch_size in (1, 6, 1000):
        assert not mismatches(run_chain(median_yaml(config), scans, batch_size), want)


def test_ranges_and_intensities_keep_separate_histories():
    scans = [(np.full(2, v, np.float32), np.full(2, 10 * v, np.float32)) for v in (1, 5, 3, 4)]
    out = run_chain(median_yaml([(MEDIAN, 3)]), scans, 1)
    assert [float(r[0]) for r, _ in out] == [1, 1, 3, 4]
    assert [float(i[1]) for _, i in out] == [10, 10, 30, 40]


def test_example_file_of_laser_filters(tmp_path, run_cli):
    """laser_filters' median_filter_5_example.yaml style: laser_filters/ prefix and `unused: 10`."""
    chain = tmp_path / "chain.yaml"
    chain.write_text(
        "scan_filter_chain:\n- type: laser_filters/LaserMedianFilter\n  name: laser_median\n  params:\n"
        "    internal_filter:\n      - name: median_5\n        type: laser_filters/MultiChannelMedianFilterFloat\n"
        "        params:\n          number_of_observations: 5\n          unused: 10\n"
    )
    result = run_cli("check", chain)
    assert result.exit_code == 0, result.output


def test_internal_filter_is_required(tmp_path, run_cli):
    chain = tmp_path / "chain.yaml"
    chain.write_text("scan_filter_chain:\n- {name: med, type: laser_filters/LaserMedianFilter, params: {}}\n")
    result = run_cli("check", chain)
    assert result.exit_code == 2 and "internal_filter" in result.stderr and "'med'" in result.stderr


def test_one_beam_scans():
    scans = [(np.array([v], np.float32), np.array([v], np.float32)) for v in (4, np.nan, 2, 8, -np.inf)]
    want = oracle_run(ArrayFilter([(MEDIAN, 3)], [(MEDIAN, 3)]), scans)
    got = run_chain(median_yaml([(MEDIAN, 3)]), scans, 2)
    assert not mismatches(got, want)
    # kth_smallest: [4, nan] -> nan, [4, nan, 2] -> nan, [nan, 2, 8] -> 8, [2, 8, -inf] -> 2
    assert same([r[0] for r, _ in got], [4, np.nan, np.nan, 8, 2])
