"""ScanBlobFilter against a line-by-line transcription of the C++ loops (float/double as in the C++)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import chain_yaml, configure, make_batch, run, run_cli_chain, same_bits
from recordings import Scan

from scanbatch.errors import ScanbatchError
from scanbatch.filters.blob import _radius, _runs
from scanbatch.simulate import simulate_scans

BLOB = "laser_filters/ScanBlobFilter"
nan, inf = math.nan, math.inf


def blobs(r: list[np.float32], min_points: int) -> list[list[int]]:
    found, blob = [], []
    for i, v in enumerate(r):
        if v < 0 or math.isnan(v):
            if len(blob) > min_points:
                found.append(blob)
            blob = []
        else:
            blob.append(i)
    if len(blob) > min_points:
        found.append(blob)
    return found


def radius_of(r: list[np.float32], blob: list[int], inc: np.float32) -> float:
    """center_x/center_y summed in double in index order, then the largest deviation (NaN ignored)."""
    cx = cy = 0.0
    for i in blob:
        cx += float(r[i])
        cy += float(r[i] * inc)  # float * float, widened
    cx /= len(blob)
    cy /= len(blob)
    radius = 0.0
    for i in blob:
        x, y = float(r[i]), float(r[i] * inc)
        radius = abs(cx - x) if radius < abs(cx - x) else radius
        radius = abs(cy - y) if radius < abs(cy - y) else radius
    return radius


def reference(ranges, inc: float, max_radius: float, min_points: int) -> list[np.float32]:
    r = [np.float32(v) for v in ranges]
    inc = np.float32(inc)
    out = [np.float32(-1.0 * abs(float(v))) for v in r]
    for blob in blobs(r, min_points):
        if radius_of(r, blob, inc) < max_radius:
            centre = blob[0] + len(blob) // 2
            out[centre] = np.float32(abs(float(r[centre])))
    return out


def check(ranges, inc=0.01, max_radius=0.1, min_points=5):
    filt = configure(BLOB, {"max_radius": max_radius, "min_points": min_points})
    batch = make_batch(ranges, angle_increment=inc)
    out = run(filt, batch)
    with np.errstate(invalid="ignore", over="ignore"):
        want = [
            reference(row, a, max_radius, min_points)
            for row, a in zip(batch.ranges.tolist(), batch.angle_increment.tolist())
        ]
    assert same_bits(out, np.array(want, np.float32).reshape(out.shape))
    return out


def test_hand_computed():
    ranges = [nan, 1.0, 1.01, 1.02, nan, 2.0, 5.0, 2.0, -1.0, 3.0, 3.0]
    out = check([ranges], max_radius=0.5, min_points=2)
    # blobs of 3 (> 2): [1..3] radius 0.01 -> centre 2 kept; [5..7] radius 2 -> dropped; [9, 10] too small
    assert same_bits(out, [[nan, -1.0, 1.01, -1.02, nan, -2.0, -5.0, -2.0, -1.0, -3.0, -3.0]])


def test_every_range_is_negated_and_zero_becomes_minus_zero():
    out = check([[0.0, 2.0, -3.0, inf, nan]], min_points=10)
    assert same_bits(out, [[-0.0, -2.0, -3.0, -inf, nan]])


def test_min_points_is_strict():
    assert same_bits(check([[1.0, 1.0, 1.0]], min_points=3), [[-1.0, -1.0, -1.0]])
    assert same_bits(check([[1.0, 1.0, 1.0]], min_points=2), [[-1.0, 1.0, -1.0]])
    assert same_bits(check([[1.0]], min_points=0), [[1.0]])


def test_inf_and_minus_zero_belong_to_blobs():
    out = check([[inf, inf, inf, 1.0, 1.0, -0.0, 1.0, 1.0]], min_points=2, max_radius=1.0)
    assert same_bits(out, [[-inf, -inf, -inf, -1.0, -1.0, -0.0, -1.0, -1.0]])  # inf: radius inf
    out = check([[nan, inf, inf, inf, nan]], min_points=2)  # all inf: every deviation is NaN, radius 0
    assert same_bits(out, [[nan, -inf, inf, -inf, nan]])
    check([[inf, inf, inf, 2.0]], inc=0.0, min_points=1)  # inf * 0 = NaN in y
    check([[inf, 1.0, 1.0, inf]], inc=-0.02, min_points=1, max_radius=10.0)


def test_y_is_range_times_increment():
    # x deviates 0.04 from the centre, but y = r * 3.0 deviates 0.12 > 0.1: the blob is dropped
    assert same_bits(check([[1.0, 1.04, 1.08]], inc=3.0, min_points=2), [[-1.0, -1.04, -1.08]])
    assert same_bits(check([[1.0, 1.04, 1.08]], inc=-0.5, min_points=2), [[-1.0, 1.04, -1.08]])


def test_radius_just_below_and_at_max_radius():
    # blob [1, 1.25]: centre 1.125, radius 0.125 exactly; kept only when max_radius > 0.125
    assert same_bits(check([[1.0, 1.25]], inc=0.0, min_points=1, max_radius=0.125), [[-1.0, -1.25]])
    assert same_bits(check([[1.0, 1.25]], inc=0.0, min_points=1, max_radius=0.12500001), [[-1.0, 1.25]])


def test_empty_and_one_beam():
    check(np.zeros((2, 0)))
    check(np.zeros((0, 4)))
    check([[1.0], [nan], [-2.0], [0.0]], min_points=0)


def test_runs_never_cross_scans():
    out = check([[5.0, 1.0, 1.0], [1.0, 1.0, 5.0]], min_points=1)
    assert same_bits(out, [[-5.0, -1.0, -1.0], [-1.0, -1.0, -5.0]])  # two blobs of 2, not one of 4


def test_ranges_of_any_memory_layout():
    """Fortran-ordered or strided ranges: the kept centres still get |r| back, in a C-contiguous output."""
    ranges = [[1.0, 1.0, 1.0, -1.0, 2.0, 2.0, 2.0], [5.0, 1.0, 1.01, 1.02, 1.0, nan, 3.0]]
    want = check(ranges, min_points=2)
    assert (want > 0).sum() == 2  # two blobs kept
    filt = configure(BLOB, {"max_radius": 0.1, "min_points": 2})
    for layout in (np.asfortranarray, lambda r: np.repeat(r, 2, axis=1)[:, ::2]):
        batch = make_batch(ranges)
        batch.ranges = layout(batch.ranges)
        assert not batch.ranges.flags.c_contiguous
        out = filt.update(batch, None).ranges
        assert out.flags.c_contiguous and same_bits(out, want)


@pytest.mark.parametrize("seed", range(6))
def test_random_scans_match_the_reference(seed):
    rng = np.random.default_rng(seed)
    beams = int(rng.integers(1, 80))
    ranges = (1.0 + rng.normal(0, rng.choice([0.001, 0.03, 0.3]), (6, beams))).astype(np.float32)
    special = rng.random((6, beams)) < rng.uniform(0.02, 0.5)
    ranges[special] = rng.choice(np.array([nan, inf, -1.0, 0.0, -0.0, 1e-30, 3e38], np.float32), special.sum())
    inc, max_radius = float(rng.choice([0.01, -0.01, 0.0, 1.5])), float(rng.choice([0.01, 0.05, 0.3]))
    check(ranges, inc=inc, max_radius=max_radius, min_points=int(rng.integers(0, 4)))


def test_simulated_scans():
    batch = simulate_scans(4, 720, seed=1)
    check(batch.ranges, inc=batch.angle_increment, max_radius=0.25, min_points=6)


@pytest.mark.parametrize("low, high", [(-9, 7), (-2, 2), (-1, 1.5)])
def test_radius_bits_equal_the_sequential_double_sums(low, high):
    """Over many orders of magnitude the sums round, so they must be taken in the C++ order; else any order."""
    rng = np.random.default_rng(7)
    ranges = (10.0 ** rng.uniform(low, high, (4, 300))).astype(np.float32)
    ranges[rng.random(ranges.shape) < 0.05] = np.nan
    ranges[:, 50:53] = 0.0
    inc = np.float32(0.0043)
    start, length = _runs(ranges >= 0)
    got = _radius(ranges * inc, ranges, start, length, np.full(start.size, inc))
    flat = [np.float32(v) for v in ranges.ravel()]
    want = [radius_of(flat, list(range(s, s + n)), inc) for s, n in zip(start.tolist(), length.tolist())]
    assert np.array_equal(got, np.array(want))


def test_parameters_are_required_and_checked():
    with pytest.raises(ScanbatchError, match="needs parameter 'min_points'"):
        configure(BLOB, {"max_radius": 0.1})
    with pytest.raises(ScanbatchError, match="needs parameter 'max_radius'"):
        configure(BLOB, {"min_points": 5}, "ros2")
    with pytest.raises(ScanbatchError, match="must be an integer"):
        configure(BLOB, {"max_radius": 0.1, "min_points": 5.0})
    with pytest.raises(ScanbatchError, match="at least 0"):
        configure(BLOB, {"max_radius": 0.1, "min_points": -1})
    with pytest.raises(ScanbatchError, match="at least 0"):
        configure(BLOB, {"max_radius": -0.1, "min_points": 1})
    assert configure(BLOB, {"max_radius": 1, "min_points": 0}).params.max_radius == 1.0


def test_cli_ros1_and_ros2_chains_agree(run_cli, tmp_path):
    ranges = [nan, 1.0, 1.01, 1.02, 1.03, nan, 2.0, inf, 2.0, 2.0]
    want = reference(ranges, 0.01, 0.1, 3)
    for flavour in ("ros1", "ros2"):
        chain = chain_yaml(BLOB, {"max_radius": 0.1, "min_points": 3}, flavour, name="blob")
        (tmp_path / flavour).mkdir()
        result, out = run_cli_chain(run_cli, tmp_path / flavour, chain, [Scan(ranges)], "rosbag1")
        assert result.exit_code == 0, result.output
        assert same_bits(list(out[0].ranges), want)
        assert same_bits(want, [nan, -1.0, -1.01, 1.02, -1.03, nan, -2.0, -inf, -2.0, -2.0])
