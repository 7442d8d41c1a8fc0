"""LaserScanMedianSpatialFilter against a plain-Python transcription of the newest ROS 2 C++."""

from __future__ import annotations

import math

import numpy as np
import pytest
from temporal_cases import POOL, run_chain, same


def spatial_median(ranges: list[float], window_size: int) -> list[float]:
    """median_spatial_filter.h update(), beam by beam (Python's sort is stable, like std::sort up to 16)."""
    if window_size % 2 == 0:
        window_size += 1
    half = window_size // 2
    out = list(ranges)
    for i in range(len(ranges)):
        valid, nan, neg, pos = [], 0, 0, 0
        for offset in range(-half, half + 1):
            index = i + offset
            if 0 <= index < len(ranges):
                v = ranges[index]
                if math.isnan(v):
                    nan += 1
                elif v == -math.inf:
                    neg += 1
                elif v == math.inf:
                    pos += 1
                else:
                    valid.append(v)
        if len(valid) >= nan and len(valid) >= neg and len(valid) >= pos:
            out[i] = sorted(valid)[len(valid) // 2]
        elif nan >= len(valid) and nan >= neg and nan >= pos:
            out[i] = math.nan
        elif neg >= len(valid) and neg >= nan and neg >= pos:
            out[i] = -math.inf
        elif pos >= len(valid) and pos >= nan and pos >= neg:
            out[i] = math.inf
    return out


def chain(window_size: int) -> str:
    return (
        "scan_filter_chain:\n- name: spatial\n  type: laser_filters/LaserScanMedianSpatialFilter\n"
        f"  params: {{window_size: {window_size}}}\n"
    )


@pytest.mark.parametrize("window_size", [1, 2, 3, 4, 5, 7, 15, 31, 41])
@pytest.mark.parametrize("beams", [1, 2, 5, 40])
def test_matches_the_cpp_transcription(window_size, beams):
    rng = np.random.default_rng(window_size * 100 + beams)
    scans = []
    for _ in range(12):
        pick = rng.random(beams) < 0.5
        ranges = np.where(pick, rng.choice(POOL, beams), rng.uniform(0, 4, beams)).astype(np.float32)
        intensities = rng.uniform(0, 100, beams).astype(np.float32)
        scans.append((ranges, intensities))
    out = run_chain(chain(window_size), scans, 5)
    for (ranges, intensities), (got, got_intensities) in zip(scans, out):
        want = spatial_median([float(v) for v in ranges], window_size)
        assert same(got, want) if window_size < 17 else np.array_equal(got, want, equal_nan=True), (
            ranges.tolist(),
            got.tolist(),
            want,
        )
        assert same(got_intensities, intensities)


def test_by_hand():
    nan, inf = math.nan, math.inf
    scans = [(np.array([1, 9, 2, nan, nan, inf, inf, 3], np.float32), np.zeros(0, np.float32))]
    ((got, _),) = run_chain(chain(3), scans, 1)
    # [1,9] -> upper median 9; [1,9,2] -> 2; [9,2,nan] -> 9; [2,nan,nan] -> NaN wins; [nan,nan,inf] -> NaN;
    # [nan,inf,inf] -> +inf; [inf,inf,3] -> +inf; [inf,3] -> tie: the finite value wins
    assert same(got, [9, 2, 9, nan, nan, inf, inf, 3])


def test_zero_median_keeps_the_sign_a_stable_sort_gives():
    scans = [(np.array([0.0, -0.0, 0.0, -0.0, -0.0], np.float32), np.zeros(0, np.float32))]
    ((got, _),) = run_chain(chain(5), scans, 1)
    want = spatial_median([0.0, -0.0, 0.0, -0.0, -0.0], 5)
    assert same(got, want) and [math.copysign(1, v) for v in want] == [-1, 1, 1, -1, -1]


@pytest.mark.parametrize("value", ["0", "-3", "3.0", "true"])
def test_window_size_must_be_a_positive_integer(value, tmp_path, run_cli):
    path = tmp_path / "chain.yaml"
    path.write_text(chain(3).replace("window_size: 3", f"window_size: {value}"))
    result = run_cli("check", path)
    assert result.exit_code == 2 and "window_size" in result.stderr


def test_window_size_is_required(tmp_path, run_cli):
    path = tmp_path / "chain.yaml"
    path.write_text(chain(3).replace("{window_size: 3}", "{}"))
    result = run_cli("check", path)
    assert result.exit_code == 2 and "needs parameter 'window_size'" in result.stderr
