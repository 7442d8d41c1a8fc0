"""InterpolationFilter against a line-by-line transcription of the C++ loop, quirks included."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import chain_yaml, configure, make_batch, run, run_cli_chain, same_bits
from recordings import Scan

from scanbatch.errors import ScanbatchError
from scanbatch.simulate import simulate_scans

INTERP = "laser_filters/InterpolationFilter"
nan, inf = math.nan, math.inf


def reference(ranges, range_min: float, range_max: float) -> list[np.float32]:
    """The C++ update(): float readings and limits, double previous/next/average (Python floats)."""
    r = [np.float32(v) for v in ranges]
    lo, hi = np.float32(range_min), np.float32(range_max)
    previous = next_valid = float(hi) - 0.01
    i = 0
    while i < len(r):
        if r[i] <= lo or r[i] >= hi:
            j, start, end = i + 1, i, i
            while j < len(r):
                if r[j] <= lo or r[j] >= hi:
                    end = j
                else:
                    next_valid = float(r[j])
                    break
                j += 1
            average = (previous + next_valid) / 2.0
            for k in range(start, end + 1):
                r[k] = np.float32(average)
            previous = next_valid
            i = j + 1
        else:
            previous = float(r[i])
            i += 1
    return r


def check(ranges, range_min=0.05, range_max=10.0):
    batch = make_batch(ranges, range_min=range_min, range_max=range_max)
    out = run(configure(INTERP, {}), batch)
    mins = np.broadcast_to(np.float32(range_min), len(batch))
    maxs = np.broadcast_to(np.float32(range_max), len(batch))
    want = [reference(row, lo, hi) for row, lo, hi in zip(batch.ranges.tolist(), mins, maxs)]
    assert same_bits(out, want)
    return out


def test_hand_computed():
    out = check([[1.0, 0.0, 2.0, 5.0, 0.0, 0.0, 7.0, 0.0]])
    assert same_bits(out, [[1, 1.5, 2, 5, 6, 6, 7, 7]])  # trailing run: (7 + stale next 7) / 2


def test_nan_counts_as_valid_and_propagates():
    out = check([[nan, 1.0, inf, -inf, 2.0, nan, 0.0, 3.0, 0.05, 10.0, inf]])
    # after the NaN at 5, the run at 6 averages NaN with 3; the trailing run averages 3 with the stale next 3
    assert same_bits(out, [[nan, 1, 1.5, 1.5, 2, nan, nan, 3, 3, 3, 3]])


def test_leading_run_uses_range_max_minus_001_in_double():
    out = check([[0.0, 0.0, 4.0]], range_max=5.0)
    assert out[0, 0] == np.float32((float(np.float32(5.0)) - 0.01 + 4.0) / 2.0)
    check([[20.0, 1.0]], range_max=3.3)  # 3.3 is inexact in float: range_max - .01 is computed in double


def test_trailing_run_without_an_earlier_run_uses_range_max():
    out = check([[1.0, 2.0, 0.0, 0.0]], range_max=8.0)
    assert same_bits(out, [[1, 2, np.float32((2.0 + 7.99) / 2), np.float32((2.0 + 7.99) / 2)]])


def test_trailing_run_reuses_next_of_the_previous_run():
    out = check([[4.0, 0.0, 6.0, 1.0, 2.0, 0.0]])
    assert out[0, 5] == np.float32((2.0 + 6.0) / 2)  # previous 2, stale next 6 (not 2)


def test_whole_invalid_scan_one_beam_and_empty():
    out = check([[0.0, inf, -1.0], [1.0, 2.0, 3.0]], range_max=[5.0, 6.0])
    assert same_bits(out[0], [np.float32(float(np.float32(5.0)) - 0.01)] * 3)
    check([[0.0], [2.0], [nan], [inf]])
    assert run(configure(INTERP, {}), make_batch(np.zeros((2, 0)))).shape == (2, 0)
    assert run(configure(INTERP, {}), make_batch(np.zeros((0, 3)))).shape == (0, 3)


def test_runs_never_cross_scans():
    out = check([[1.0, 2.0, 0.0], [0.0, 3.0, 4.0], [0.0, 0.0, 0.0], [5.0, 0.0, 6.0]])
    assert out[1, 0] == np.float32((9.99 + 3.0) / 2)


def test_exact_limits_are_invalid_and_per_scan():
    lo, hi = np.float32(0.1), np.float32(0.3)
    ranges = [[0.2, lo, 0.2, hi, 0.2, np.nextafter(lo, 1), np.nextafter(hi, 0)]] * 2
    out = check(ranges, range_min=[lo, 0.0], range_max=[hi, 1.0])
    assert out[0, 1] == np.float32(0.2) and out[1, 1] == lo


@pytest.mark.parametrize("seed", range(6))
def test_random_scans_match_the_reference(seed):
    rng = np.random.default_rng(seed)
    values = np.array([nan, inf, -inf, 0.0, -0.0, -1.0, 0.05, 10.0, 9.999999, 0.0500001], np.float32)
    beams = int(rng.integers(1, 40))
    ranges = rng.uniform(0.0, 11.0, (8, beams)).astype(np.float32)
    special = rng.random((8, beams)) < rng.uniform(0.05, 0.9)
    ranges[special] = rng.choice(values, special.sum())
    check(ranges, range_min=rng.choice([0.0, 0.05, 1.0], 8), range_max=rng.choice([10.0, 5.0, np.inf], 8))


def test_simulated_scans_with_many_invalid_readings():
    batch = simulate_scans(6, 360, seed=2)
    ranges = batch.ranges.copy()
    ranges[:, ::7] = np.inf
    check(ranges, range_min=0.5, range_max=4.0)


def test_takes_no_parameters():
    with pytest.raises(ScanbatchError, match="has no parameter"):
        configure(INTERP, {"window": 3})


def test_cli(run_cli, tmp_path):
    scans = [
        Scan([0.0, 1.0, inf, 3.0, nan, 0.01], range_max=5.0),
        Scan([2.0, 99.0], range_min=0.1, range_max=50.0, frame_id="rear"),
    ]
    result, out = run_cli_chain(run_cli, tmp_path, chain_yaml(INTERP, {}, name="ip"), scans)
    assert result.exit_code == 0, result.output
    assert same_bits(list(out[0].ranges), reference(scans[0].ranges, 0.05, 5.0))
    assert same_bits(list(out[1].ranges), [2.0, np.float32((2.0 + 49.99) / 2)])
