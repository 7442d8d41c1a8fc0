"""LaserScanBinningFilter against a plain-Python transcription of the ROS 2 C++ (float32 arithmetic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from temporal_cases import same

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

f32 = np.float32


def binning(scan: dict, bins: int) -> dict:
    """binning_filter.h update(); out-of-range bins (UB in the C++) dropped, missing intensities NaN."""
    increment = f32(f32(scan["angle_max"] - scan["angle_min"]) / f32(bins))
    ranges, intensities = [math.nan] * bins, [math.nan] * bins
    for i in range(len(scan["ranges"])):
        with np.errstate(invalid="ignore", divide="ignore"):
            position = f32(f32(f32(i) * scan["angle_increment"]) / increment)
        if not math.isfinite(position) or math.floor(position) < 0 or math.floor(position) >= bins:
            continue
        index = math.floor(position)
        ranges[index] = scan["ranges"][i]
        if i < len(scan["intensities"]):
            intensities[index] = scan["intensities"][i]
    angle_max = f32(scan["angle_min"] + f32(f32(bins) * increment))
    return {"ranges": ranges, "intensities": intensities, "angle_increment": increment, "angle_max": angle_max}


def run(bins: int, scans: list[dict]) -> ScanBatch:
    config = parse_chain(
        f"c:\n- {{name: bin, type: laser_filters/LaserScanBinningFilter, params: {{num_bins: {bins}}}}}\n", "c.yaml"
    )
    batch = ScanBatch.empty(len(scans), len(scans[0]["ranges"]), len(scans[0]["intensities"]))
    for t, scan in enumerate(scans):
        batch.ranges[t] = scan["ranges"]
        batch.intensities[t] = scan["intensities"]
        for name in ("angle_min", "angle_max", "angle_increment"):
            getattr(batch, name)[t] = scan[name]
    batch.scan_time[:] = 0.1
    return FilterChain(config).update(batch, FilterContext())


def scan(beams, angle_min, increment, rng, intensities=None, angle_max=None):
    return {
        "ranges": rng.uniform(0.1, 10, beams).astype(f32),
        "intensities": rng.uniform(0, 100, beams if intensities is None else intensities).astype(f32),
        "angle_min": f32(angle_min),
        "angle_increment": f32(increment),
        "angle_max": f32(angle_min + (beams - 1) * increment) if angle_max is None else f32(angle_max),
    }


@pytest.mark.parametrize("bins", [1, 7, 100, 359, 360, 720, 1000])
def test_matches_the_cpp_transcription(bins):
    rng = np.random.default_rng(bins)
    beams = 720
    scans = [
        scan(beams, -math.pi, 2 * math.pi / beams, rng),
        scan(beams, -math.pi, 2 * math.pi / beams, rng, angle_max=math.pi),
        scan(beams, 2.0, -0.004, rng),  # clockwise
        scan(beams, -1.0, 0.003, rng, angle_max=0.5),  # arc shorter than the beams: the tail is dropped
        scan(beams, 0.0, 0.0, rng),  # no arc: every position is NaN
        scan(beams, -1.0, 0.003, rng, angle_max=-2.0),  # arc against the increment: only beam 0 lands
    ]
    out = run(bins, scans)
    assert out.ranges.shape == (len(scans), bins) and out.intensities.shape == (len(scans), bins)
    for t, s in enumerate(scans):
        want = binning(s, bins)
        assert same(out.ranges[t], want["ranges"]), t
        assert same(out.intensities[t], want["intensities"]), t
        assert out.angle_increment[t].view(np.int32) == f32(want["angle_increment"]).view(np.int32)
        assert out.angle_max[t].view(np.int32) == f32(want["angle_max"]).view(np.int32)
        assert out.angle_min[t] == s["angle_min"] and out.scan_time[t] == f32(0.1)


def test_many_geometries_in_one_batch():
    rng = np.random.default_rng(2)
    scans = [scan(300, -1.0 - 0.01 * t, 0.006 + 0.0001 * t, rng) for t in range(40)]
    scans[5] = scan(300, 1.0, -0.006, rng)
    out = run(50, scans)
    for t, s in enumerate(scans):
        want = binning(s, 50)
        assert same(out.ranges[t], want["ranges"]) and same(out.intensities[t], want["intensities"]), t


def test_by_hand():
    s = {
        "ranges": np.array([1, 2, 3, 4, 5], f32),
        "intensities": np.array([10, 20], f32),
        "angle_min": f32(0.0),
        "angle_increment": f32(0.25),
        "angle_max": f32(1.0),
    }
    out = run(2, [s])  # bins of 0.5 rad: beams 0,1 -> bin 0 (last wins: 2); 2,3 -> bin 1 (4); beam 4 is bin 2: out
    assert same(out.ranges[0], [2, 4]) and same(out.intensities[0], [20, math.nan])
    assert out.angle_increment[0] == f32(0.5) and out.angle_max[0] == f32(1.0)


def test_no_intensities_give_nan_intensities():
    rng = np.random.default_rng(1)
    out = run(10, [scan(50, -1, 0.04, rng, intensities=0)])
    assert out.intensities.shape == (1, 10) and np.isnan(out.intensities).all()
    assert not np.isnan(out.ranges).any()


@pytest.mark.parametrize("value", ["0", "-1", "359.0"])
def test_num_bins_must_be_a_positive_integer(value, tmp_path, run_cli):
    path = tmp_path / "chain.yaml"
    path.write_text(f"c:\n- {{name: bin, type: laser_filters/LaserScanBinningFilter, params: {{num_bins: {value}}}}}\n")
    result = run_cli("check", path)
    assert result.exit_code == 2 and "num_bins" in result.stderr


def test_last_beam_wins_in_any_order():
    from scanbatch.filters.binning import _shadowed

    index = np.array([[0, 2, 0, -1, 2, 1], [1, 1, -1, 1, 0, -1]])
    assert _shadowed(index, 3).tolist() == [
        [True, True, False, False, False, False],
        [True, True, True, False, False, False],
    ]
