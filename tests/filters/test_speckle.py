"""LaserScanSpeckleFilter against a plain-Python transcription of the C++ (noetic-devel and ROS 2 2.0.9)."""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math

import numpy as np
import pytest
from chain_run import bare_batch as batch_of
from chain_run import identical_bits as same_bits
from conftest import PARITY
from parity import build_input, compare_scan, output_scans
from recordings import Scan, write_recording

from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError
from scanbatch.filters.registry import build_filter
from scanbatch.filters.speckle import _squared_limit
from scanbatch.flavour import ROS1, ROS2
from scanbatch.scan import ScanBatch

_LIBM = ctypes.CDLL(ctypes.util.find_library("m"))
_LIBM.cosf.restype, _LIBM.cosf.argtypes = ctypes.c_float, [ctypes.c_float]
NAN = np.float32(np.nan)
SPECIAL = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, 1e-40, 3e38, 100.0], np.float32)


def cosf(x: np.float32) -> np.float32:
    return np.float32(_LIBM.cosf(float(x)))


# --- the C++, transcribed loop by loop (float32 where the C++ uses float, Python floats for double) ---


def distance_window_valid(r: list[np.float32], idx: int, window: int, mrd: float) -> bool:
    first = r[idx]
    if first != first:
        return False
    for i in range(idx + 1, min(idx + window, len(r))):
        neighbour = r[i]
        if neighbour != neighbour or float(abs(np.float32(neighbour - first))) > mrd:
            return False
    return True


def radius_window_valid(r: list[np.float32], idx: int, window: int, mrd: float, inc: np.float32) -> bool:
    found = 0
    y = -window
    while y < window + 1 and found < window:
        j = idx + y
        if 0 <= j < len(r) and j != idx and not math.isnan(r[j]):
            r1, r2 = r[idx], r[j]
            product = np.float32(np.float32(np.float32(2) * r1) * r2) * cosf(np.float32(y) * inc)
            argument = float(r1) * float(r1) + float(r2) * float(r2) - float(product)
            d = np.float32(math.sqrt(argument)) if argument >= 0 else NAN
            if float(d) <= mrd:
                found += 1
        y += 1
    return found >= window


def cpp_speckle(ranges, inc, filter_type, max_range, mrd, window, flavour=ROS1):
    """The C++ update(): None when it returns false, else the output ranges."""
    with np.errstate(all="ignore"):
        r = [np.float32(v) for v in ranges]
        size = len(r)
        if size <= window + 1:
            return None

        def check(i):
            if filter_type == 0:
                return distance_window_valid(r, i, window, mrd)
            return radius_window_valid(r, i, window, mrd, np.float32(inc))

        if flavour == ROS1:
            valid = [float(v) > max_range for v in r]
            for i in range(size - window + 1):
                if check(i):
                    for j in range(i, i + window):
                        valid[j] = True
        else:
            valid = [False] * size
            for idx in range(size - window + 1):
                window_valid = check(idx)
                for k in range(window):
                    j = idx + k
                    if j < size:
                        valid[j] = valid[j] or window_valid or float(r[j]) > max_range
        return np.array([v if ok else NAN for v, ok in zip(r, valid)], np.float32)


# --- helpers ---


def speckle(flavour=ROS1, **params):
    body = ", ".join(f"{k}: {v}" for k, v in params.items())
    chain = parse_chain(
        f"scan_filter_chain:\n- {{name: sp, type: laser_filters/LaserScanSpeckleFilter, params: {{{body}}}}}\n",
        "chain.yaml",
        flavour,
    )
    return build_filter(chain.filters[0], flavour)


def check_against_cpp(batch: ScanBatch, flavour=ROS1, **params) -> ScanBatch:
    p = {"filter_type": 0, "max_range": 2.0, "max_range_difference": 0.4, "filter_window": 4} | params
    out = speckle(flavour, **p).update(batch, None)
    assert not (out.ranges is batch.ranges and not out.ok.all())
    for i in range(len(batch)):
        want = cpp_speckle(
            batch.ranges[i],
            batch.angle_increment[i],
            p["filter_type"],
            float(p["max_range"]),
            float(p["max_range_difference"]),
            p["filter_window"],
            flavour,
        )
        if want is None:
            assert not out.ok[i], f"scan {i}: the C++ returns false"
        else:
            assert out.ok[i]
            assert same_bits(out.ranges[i], want), f"scan {i}\n{out.ranges[i]}\n{want}\n{batch.ranges[i]}"
    return out


def random_ranges(rng, n, beams, grid=0.1, special=0.1):
    """Walls with noise, values on a grid (so many differences sit at the threshold) and special values."""
    walls = rng.uniform(0.3, 4.0, (n, 1)) + np.cumsum(rng.choice([0.0, 0.0, grid, -grid, 1.0], (n, beams)), axis=1)
    r = np.where(rng.random((n, beams)) < 0.5, np.round(walls / grid) * grid, walls + rng.normal(0, grid, (n, beams)))
    r = np.where(rng.random((n, beams)) < special, rng.choice(SPECIAL, (n, beams)), r)
    return r.astype(np.float32)


# --- values ---


def test_distance_by_hand():
    # window 2, max_range 10, mrd 0.1: pairs within 0.1 keep both; an isolated point goes.
    out = speckle(filter_type=0, max_range=10.0, max_range_difference=0.1, filter_window=2).update(
        batch_of([1.0, 1.05, 3.0, 1.1, 1.15, np.inf, np.inf, np.nan, 20.0]), None
    )
    want = [1.0, 1.05, np.nan, 1.1, 1.15, np.inf, np.inf, np.nan, 20.0]  # inf - inf is NaN: not > mrd
    np.testing.assert_array_equal(out.ranges[0], np.float32(want))


def test_radius_outlier_by_hand():
    # 1 rad apart, 1 m ranges: chord 2 sin(0.5) = 0.959; mrd 1.0 keeps neighbours, mrd 0.9 does not.
    r = [1.0, 1.0, 1.0, 1.0]
    kept = speckle(filter_type=1, max_range=5.0, max_range_difference=1.0, filter_window=1).update(
        batch_of(r, 1.0), None
    )
    gone = speckle(filter_type=1, max_range=5.0, max_range_difference=0.9, filter_window=1).update(
        batch_of(r, 1.0), None
    )
    np.testing.assert_array_equal(kept.ranges[0], np.float32(r))
    assert np.isnan(gone.ranges[0]).all()


@pytest.mark.parametrize("filter_type", [0, 1])
@pytest.mark.parametrize("window", [1, 2, 3, 5])
def test_random_scans_match_the_cpp(filter_type, window):
    rng = np.random.default_rng(window * 10 + filter_type)
    batch = batch_of(random_ranges(rng, 12, 40), inc=0.0174533)
    check_against_cpp(batch, filter_type=filter_type, max_range=3.0, max_range_difference=0.1, filter_window=window)
    check_against_cpp(
        batch, ROS2, filter_type=filter_type, max_range=3.0, max_range_difference=0.1, filter_window=window
    )


@pytest.mark.parametrize("filter_type", [0, 1])
def test_thresholds_to_the_ulp(filter_type):
    """Differences and distances one ulp either side of max_range_difference (float32 vs double)."""
    rng = np.random.default_rng(7)
    mrd, inc = 0.1, np.float32(0.01)
    base = rng.uniform(0.5, 3.0, 30).astype(np.float32)
    if filter_type == 0:
        partner = base + np.float32(mrd)
    else:  # the range r2 at chord mrd from (r1, 0) seen inc away: r2 = r1 cos + sqrt(mrd^2 - r1^2 sin^2)
        s, c = math.sin(inc), math.cos(inc)
        partner = (base * c + np.sqrt(np.maximum(mrd**2 - (base * s) ** 2, 0))).astype(np.float32)
    steps = rng.integers(-3, 4, base.shape)
    for i, k in enumerate(steps):
        for _ in range(abs(int(k))):
            partner[i] = np.nextafter(partner[i], np.float32(np.inf) if k > 0 else np.float32(0))
    rows = np.stack([base, partner, np.full_like(base, 0.2), np.full_like(base, 5.0)], axis=1)
    rows = np.tile(rows, (1, 3))  # 12 beams: pairs then far points
    check_against_cpp(
        batch_of(rows, inc), filter_type=filter_type, max_range=4.0, max_range_difference=mrd, filter_window=1
    )
    check_against_cpp(
        batch_of(rows, inc), filter_type=filter_type, max_range=4.0, max_range_difference=mrd, filter_window=2
    )


def test_max_range_is_a_double_threshold():
    # float32(0.1) = 0.10000000149 > 0.1: "> max_range" in double keeps it (comparing in float32 would not).
    r = np.float32([0.1, 5.0, 0.1, 9.0, np.nextafter(np.float32(0.1), np.float32(0)), 7.0])
    out = check_against_cpp(batch_of(r), filter_type=0, max_range=0.1, max_range_difference=0.01, filter_window=2)
    assert out.ranges[0, 0] == r[0] and np.isnan(out.ranges[0, 4])


def test_distance_exactly_at_the_float32_of_the_threshold():
    """|r2 - r1| == float32(0.1) is > 0.1 in double: the window is invalid (a float32 comparison keeps it)."""
    f = np.float32(0.1)
    rows = [[0.0, f, 5.0, 5.5], [-0.0, -f, 5.0, 5.5], [f, np.float32(2) * f, 5.0, 5.5], [1.0, 1.0 + f, 5.0, 5.5]]
    out = check_against_cpp(batch_of(rows), filter_type=0, max_range=3.0, max_range_difference=0.1, filter_window=2)
    assert np.isnan(out.ranges[:3, :2]).all()


def test_clockwise_and_per_scan_geometry():
    rng = np.random.default_rng(3)
    batch = batch_of(random_ranges(rng, 8, 30))
    batch.angle_increment[:] = np.float32([-0.02, 0.02, 0.0, 0.1, -0.1, 0.3, 1e-4, 0.02])
    check_against_cpp(batch, filter_type=1, max_range=3.0, max_range_difference=0.15, filter_window=2)
    check_against_cpp(batch, filter_type=1, max_range=3.0, max_range_difference=0.15, filter_window=3)


def test_increments_an_ulp_apart():
    rng = np.random.default_rng(15)
    batch = batch_of(random_ranges(rng, 6, 30))
    batch.angle_increment[:] = np.float32(0.01) + np.arange(6, dtype=np.float32) * np.float32(1e-9)
    check_against_cpp(batch, filter_type=1, max_range=3.0, max_range_difference=0.05, filter_window=2)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_radius_outlier_cosines_are_kept_per_increment(flavour, monkeypatch):
    """Increments varying scan to scan among a few values: C cosf is called only for the first batch."""
    from scanbatch.filters.kernels import libm

    calls = []
    real = libm._FUNCTIONS["cos"]
    monkeypatch.setitem(libm._FUNCTIONS, "cos", lambda x: calls.append(x) or real(x))
    p = {"filter_type": 1, "max_range": 3.0, "max_range_difference": 0.15, "filter_window": 2}
    f = speckle(flavour, **p)
    incs = np.float32(0.01) * np.float32([1.0, 1.001, 1.002])
    rng = np.random.default_rng(31)
    for round_ in range(3):
        batch = batch_of(random_ranges(rng, 6, 30))
        batch.angle_increment[:] = np.concatenate([incs, incs[rng.integers(0, 3, 3)]])
        out = f.update(batch, None)
        assert (0 < len(calls) <= 3 * 5) if round_ == 0 else not calls  # cosf(y * inc), y = -2..2, once
        calls.clear()
        for i in range(len(batch)):
            want = cpp_speckle(batch.ranges[i], batch.angle_increment[i], 1, 3.0, 0.15, 2, flavour)
            assert same_bits(out.ranges[i], want)


def test_huge_ranges_use_both_products():
    """(2 * r1) * r2 != (2 * r2) * r1 when a doubling overflows: each beam gets its own distance."""
    # beam 0: (2 * 3e38) * 0.5 = inf, no neighbour; beam 1: (2 * 0.5) * 3e38 is finite, beam 0 is its neighbour.
    out = check_against_cpp(
        batch_of([3e38, 0.5, np.nan, np.nan], 1e-3), filter_type=1, max_range=3.2e38, max_range_difference=3.1e38,
        filter_window=1,
    )  # fmt: skip
    assert np.isnan(out.ranges[0, 0]) and out.ranges[0, 1] == np.float32(0.5)
    r = np.float32([[3e38, 0.5, 0.5, 3e38, 1.0, 1.0, 2e38, 0.25, 1.0, 1.0]])
    check_against_cpp(batch_of(r, 1e-30), filter_type=1, max_range=100.0, max_range_difference=3e38, filter_window=1)
    check_against_cpp(batch_of(r, 0.5), filter_type=1, max_range=100.0, max_range_difference=1.0, filter_window=1)


def test_cosf_is_the_c_librarys():
    """The RadiusOutlier (and shadows) tables use C cosf: numpy's float32 cos differs by an ulp at times."""
    from scanbatch.filters.kernels import libm

    x = (np.arange(-200, 201, dtype=np.float32)[:, None] * np.float32([0.0174533, 0.0058124, 0.0043633, 1e-3])).ravel()
    want = np.array([cosf(v) for v in x], np.float32)
    assert same_bits(libm.cosf(x), want)
    assert not same_bits(np.cos(x), want)  # why the C function is called


def test_radius_threshold_depends_on_the_cosf_ulp():
    """A distance that sits on max_range_difference with glibc's cosf and crosses it with numpy's."""
    from scanbatch.filters.base import at_most

    rng = np.random.default_rng(2)
    incs = rng.uniform(0.001, 0.5, 2000).astype(np.float32)
    inc = next(a for a in incs if np.cos(a) < cosf(a))
    c_c, c_np = cosf(inc), np.cos(inc)

    def x_of(r1, r2, c):
        return float(r1) ** 2 + float(r2) ** 2 - float(np.float32(np.float32(2) * r1) * r2 * c)

    for _ in range(20000):
        r1, r2 = np.float32(rng.uniform(0.5, 3.0, 2))
        limit = np.float32(math.sqrt(x_of(r1, r2, c_c)))
        if at_most(float(limit)) == limit and np.float32(math.sqrt(x_of(r1, r2, c_np))) > limit:
            break
    else:
        pytest.fail("no such pair found")
    ranges = np.float32([r1, r2, np.nan, np.nan])
    out = check_against_cpp(
        batch_of(ranges, inc), filter_type=1, max_range=100.0, max_range_difference=float(limit), filter_window=1
    )
    assert out.ranges[0, 0] == r1  # its neighbour is within the limit, by cosf's ulp


def test_negative_root_argument_never_counts():
    """Equal ranges seen at angle 0: float32(2 r r) may round above r^2 + r^2; sqrt(negative) is NaN in the C++."""
    r = next(v for v in np.float32(np.linspace(1, 2, 1000)) if float(np.float32(2) * v * v) > 2 * float(v) ** 2)
    for inc in (0.0, -0.0):
        out = check_against_cpp(
            batch_of([r, r, np.nan, np.nan], inc),
            filter_type=1,
            max_range=5.0,
            max_range_difference=1.0,
            filter_window=1,
        )
        assert np.isnan(out.ranges).all()


def test_big_window():
    rng = np.random.default_rng(5)
    batch = batch_of(random_ranges(rng, 3, 60, special=0.02))
    for window in (20, 57, 58):  # 58: 60 beams <= 58 + 1 + 1 fails
        check_against_cpp(batch, filter_type=0, max_range=3.0, max_range_difference=1.0, filter_window=window)
        check_against_cpp(batch, filter_type=1, max_range=3.0, max_range_difference=1.0, filter_window=window)


def test_big_window_counts_past_255():
    r = np.full((1, 300), 1.0, np.float32)
    r[0, 150] = 50.0
    out = check_against_cpp(
        batch_of(r, 1e-4), filter_type=1, max_range=100.0, max_range_difference=1.0, filter_window=140
    )
    assert np.isnan(out.ranges).sum() == 0  # every window start 0..160 has >= 140 neighbours


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_tiny_scans_fail(flavour):
    for beams in (0, 1, 2, 5, 6):
        batch = batch_of(np.ones((2, beams), np.float32))
        out = speckle(flavour, filter_type=0, max_range=2.0, max_range_difference=0.4, filter_window=4).update(
            batch, None
        )
        assert out.ok.tolist() == [beams > 5] * 2


def test_never_writes_its_input():
    batch = batch_of(random_ranges(np.random.default_rng(1), 4, 50))
    before = batch.ranges.copy()
    for t in (0, 1):
        speckle(filter_type=t, max_range=3.0, max_range_difference=0.05, filter_window=2).update(batch, None)
    assert same_bits(batch.ranges, before)


def test_squared_limit_is_the_root_boundary():
    rng = np.random.default_rng(0)
    limits = [np.float32(0), np.float32(1e-45), np.float32(0.1), np.finfo(np.float32).max]
    for limit in limits + list(rng.uniform(0, 50, 50).astype(np.float32)):
        x = _squared_limit(limit)
        around = [x]
        for direction in (math.inf, -math.inf):
            v = x
            for _ in range(4):
                v = math.nextafter(v, direction)
                around.append(v)
        around = np.array([*around, 0.0, -0.0, -1e-300, math.inf, math.nan])
        with np.errstate(all="ignore"):
            want = np.sqrt(around).astype(np.float32) <= limit
        np.testing.assert_array_equal((around >= 0) & (around <= x), want)


# --- parameters ---


def test_noetic_defaults_and_ros2_requirements():
    p = speckle(ROS1).params
    assert (p.filter_type, p.max_range, p.max_range_difference, p.filter_window) == (0, 2.0, 0.4, 4)
    for missing in ("filter_type", "max_range", "max_range_difference", "filter_window"):
        given = {"filter_type": 0, "max_range": 2.0, "max_range_difference": 0.4, "filter_window": 4}
        del given[missing]
        with pytest.raises(ScanbatchError, match=f"needs parameter '{missing}'"):
            speckle(ROS2, **given)


@pytest.mark.parametrize(
    "params, message",
    [
        ({"filter_type": 2}, "between 0 and 1"),
        ({"filter_window": 0}, "at least 1"),
        ({"filter_window": 2.0}, "must be an integer"),
        ({"filter_type": 1.0}, "must be an integer"),
        ({"max_range": -1.0}, "at least 0"),
        ({"max_range_difference": ".nan"}, "at least 0"),
        ({"max_range": "'far'"}, "must be a number"),
    ],
)
def test_bad_parameters_are_refused(params, message):
    with pytest.raises(ScanbatchError, match=message) as err:
        speckle(ROS1, **params)
    assert "chain.yaml:2" in str(err.value) and next(iter(params)) in str(err.value)


# --- the documented departure: filter_type honoured as written ---


def test_type1_departure_from_noetic_yaml(tmp_path, run_cli):
    """speckle_type1_*: Noetic ignored filter_type: 1 from YAML and ran Distance; scanbatch runs RadiusOutlier."""
    cases = [json.loads(p.read_text()) for p in sorted(PARITY.glob("speckle_type1_*.json"))]
    assert cases
    differing = 0
    for case in cases:
        chain = tmp_path / "chain.yaml"
        chain.write_text(case["chain_yaml"])
        source = build_input(case, tmp_path / "in.mcap", "mcap", "cdr")
        result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--quiet", "--force")
        assert result.exit_code == 0, result.output
        got = output_scans(tmp_path / "out.mcap", "mcap", "cdr")
        params = next(iter(parse_chain(case["chain_yaml"], "c").filters)).params
        assert params["filter_type"] == 1
        for (_, scan), given, noetic in zip(got, case["inputs"], case["outputs"], strict=True):
            args = (
                given["angle_increment"],
                params["max_range"],
                params["max_range_difference"],
                params["filter_window"],
            )
            radius = cpp_speckle(given["ranges"], np.float32(args[0]), 1, *args[1:])
            distance = cpp_speckle(given["ranges"], np.float32(args[0]), 0, *args[1:])
            assert not compare_scan(noetic["scan"], scan_with(given, distance), "noetic ran Distance")
            assert same_bits(np.asarray(scan.ranges, np.float32), radius)  # scanbatch: RadiusOutlier
            differing += not same_bits(radius, distance)
    assert differing, "the vectors no longer show the departure"


def scan_with(given: dict, ranges: np.ndarray):
    """A rosbags-like object holding a parity input with other ranges, for compare_scan."""
    from types import SimpleNamespace

    h = given["header"]
    stamp = SimpleNamespace(sec=h["stamp_sec"], nanosec=h["stamp_nsec"])
    fields = {k: float(np.float32(float(given[k]))) for k in given if k not in ("header", "ranges", "intensities")}
    intensities = [float(v) for v in given["intensities"]]
    header = SimpleNamespace(stamp=stamp, frame_id=h["frame_id"])
    return SimpleNamespace(header=header, ranges=ranges.tolist(), intensities=intensities, **fields)


# --- through the CLI ---


def test_cli_ros2_chain_radius_outlier(tmp_path, run_cli):
    rng = np.random.default_rng(11)
    ranges = random_ranges(rng, 4, 50)
    scans = [
        Scan(ranges=r.tolist(), angle_increment=float(np.float32(0.0123)), sec=100 + i) for i, r in enumerate(ranges)
    ]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text(
        "scan_to_scan_filter_chain:\n  ros__parameters:\n    filter1:\n      name: sp\n"
        "      type: laser_filters/LaserScanSpeckleFilter\n"
        "      params: {filter_type: 1, max_range: 3.0, max_range_difference: 0.2, filter_window: 2}\n"
    )
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--quiet")
    assert result.exit_code == 0, result.output
    got = output_scans(tmp_path / "out.mcap", "mcap", "cdr")
    assert len(got) == 4
    for (_, scan), r in zip(got, ranges):
        want = cpp_speckle(r, np.float32(0.0123), 1, 3.0, 0.2, 2, ROS2)
        assert same_bits(np.asarray(scan.ranges, np.float32), want)


def test_cli_small_scans_get_no_output_and_bad_window_exits_2(tmp_path, run_cli):
    scans = [Scan(ranges=[1.0] * beams, sec=100 + beams) for beams in (3, 8, 4, 9)]
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text("- {name: sp, type: laser_filters/LaserScanSpeckleFilter, params: {filter_window: 4}}\n")
    result = run_cli("filter", source, tmp_path / "out.bag", "--chain", chain, "--quiet")
    assert result.exit_code == 0, result.output
    assert [len(s.ranges) for _, s in output_scans(tmp_path / "out.bag", "rosbag1", "none")] == [8, 9]
    chain.write_text("- {name: sp, type: laser_filters/LaserScanSpeckleFilter, params: {filter_window: 4.0}}\n")
    result = run_cli("filter", source, tmp_path / "bad.bag", "--chain", chain)
    assert result.exit_code == 2
    assert "filter_window" in result.stderr and "integer" in result.stderr
    assert not (tmp_path / "bad.bag").exists()


def test_catalog_states_the_departure(run_cli):
    result = run_cli("filters", "LaserScanSpeckleFilter")
    assert result.exit_code == 0
    assert result.output.startswith("laser_filters/LaserScanSpeckleFilter\n")
    assert "filter_type is honoured as written" in result.output


@pytest.mark.parametrize("filter_type", [0, 1])
def test_batching_does_not_change_results(filter_type):
    """Several blocks of scans at once == one scan at a time == the C++ (on a sample)."""
    from scanbatch.simulate import simulate_scans

    batch = simulate_scans(70, 1081, fov=math.radians(270))
    f = speckle(filter_type=filter_type, max_range=6.0, max_range_difference=0.05, filter_window=3)
    whole = f.update(batch, None).ranges
    for i in (0, 31, 32, 69):
        assert same_bits(whole[i], f.update(batch.select(np.array([i])), None).ranges[0])
    want = cpp_speckle(batch.ranges[31], batch.angle_increment[31], filter_type, 6.0, 0.05, 3)
    assert same_bits(whole[31], want)
