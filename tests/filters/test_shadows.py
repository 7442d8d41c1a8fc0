"""ScanShadowsFilter against plain-Python transcriptions of the C++ (noetic-devel and ROS 2 2.0.9)."""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math

import numpy as np
import pytest
from chain_run import bare_batch as batch_of
from chain_run import identical_bits as same_bits
from parity import output_scans
from recordings import Scan, write_recording

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError
from scanbatch.filters.notes import collected
from scanbatch.filters.registry import build_filter
from scanbatch.flavour import ROS1, ROS2
from scanbatch.scan import ScanBatch

_LIBM = ctypes.CDLL(ctypes.util.find_library("m"))
for _name in ("sinf", "cosf", "tanf"):
    getattr(_LIBM, _name).restype, getattr(_LIBM, _name).argtypes = ctypes.c_float, [ctypes.c_float]
NAN = np.float32(np.nan)
SPECIAL = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, 1e-40, 100.0], np.float32)


def c(name: str, x) -> np.float32:
    return np.float32(getattr(_LIBM, name)(float(np.float32(x))))


# --- the C++, transcribed loop by loop ---


def tangents(min_angle: float, max_angle: float) -> tuple[np.float32, np.float32]:
    """ScanShadowDetector::configure(from_degrees(min), from_degrees(max)) with the clamps already applied."""
    low = c("tanf", np.float32(min_angle * math.pi / 180.0))
    high = c("tanf", np.float32(max_angle * math.pi / 180.0))
    return (-low if low < 0.0 else low), (-high if high > 0.0 else high)


def is_shadow(r1, r2, s, co, low, high) -> bool:
    y = np.float32(r2 * s)
    x = np.float32(r1 - np.float32(r2 * co))
    t = np.float32(np.float32(abs(y)) / x)
    if t > 0:
        return bool(t < low)
    return bool(t > high)


def noetic_shadows(ranges, inc, min_angle, max_angle, window, neighbors=0, remove_start=False):
    """ScanShadowsFilter::update with prepareForInput's table (float accumulation, fabs(sinf), cosf)."""
    with np.errstate(all="ignore"):
        r = [np.float32(v) for v in ranges]
        inc = np.float32(inc)
        low, high = tangents(min_angle, max_angle)
        sin_map, cos_map = [], []
        angle = np.float32(np.float32(-window) * inc)
        for _ in range(-window, window + 1):
            sin_map.append(np.float32(abs(c("sinf", angle))))
            cos_map.append(c("cosf", angle))
            angle = np.float32(angle + inc)
        out = list(r)
        size = len(r)
        for i in range(size):
            for y in range(max(-i, -window), min(size - i, window + 1)):
                if y == 0:
                    continue
                if is_shadow(r[i], r[i + y], sin_map[y + window], cos_map[y + window], low, high):
                    for index in range(max(i - neighbors, 0), min(i + neighbors, size - 1) + 1):
                        if r[i] < r[index]:
                            out[index] = NAN
                    if remove_start:
                        out[i] = NAN
                    break
        return np.array(out, np.float32)


def ros2_shadows(ranges, inc, min_angle, max_angle, window, neighbors=0, remove_start=False):
    """The ROS 2 (2.0.9) update: sinf/cosf of y * angle_increment per pair, a set of indices to delete."""
    with np.errstate(all="ignore"):
        r = [np.float32(v) for v in ranges]
        inc = np.float32(inc)
        low, high = tangents(min_angle, max_angle)
        out = list(r)
        delete = set()
        size = len(r)
        for i in range(size):
            for y in range(-window, window + 1):
                j = i + y
                if j < 0 or j >= size or i == j:
                    continue
                angle = np.float32(np.float32(y) * inc)
                if is_shadow(r[i], r[j], c("sinf", angle), c("cosf", angle), low, high):
                    for index in range(max(i - neighbors, 0), min(i + neighbors, size - 1) + 1):
                        if r[i] < r[index]:
                            delete.add(index)
                    if remove_start:
                        out[i] = NAN
        for index in delete:
            out[index] = NAN
        return np.array(out, np.float32)


# --- helpers ---


def shadows(flavour=ROS1, **params):
    if flavour == ROS2:  # ROS 2 declares the angles as doubles and refuses an integer
        params = {k: float(v) if k.endswith("_angle") and isinstance(v, int) else v for k, v in params.items()}
    body = ", ".join(f"{k}: {v}" for k, v in params.items())
    chain = parse_chain(
        f"scan_filter_chain:\n- {{name: sh, type: laser_filters/ScanShadowsFilter, params: {{{body}}}}}\n",
        "chain.yaml",
        flavour,
    )
    return build_filter(chain.filters[0], flavour)


def check_against_cpp(batch: ScanBatch, flavour=ROS1, **params) -> ScanBatch:
    p = {"min_angle": 10.0, "max_angle": 170.0, "window": 1, "neighbors": 0, "remove_shadow_start_point": False}
    p |= params
    yaml_params = {k: str(v).lower() if isinstance(v, bool) else v for k, v in p.items()}
    out = shadows(flavour, **yaml_params).update(batch, None)
    assert out.ok.all()
    oracle = noetic_shadows if flavour == ROS1 else ros2_shadows
    args = (p["min_angle"], p["max_angle"], p["window"], p["neighbors"], p["remove_shadow_start_point"])
    for i in range(len(batch)):
        want = oracle(batch.ranges[i], batch.angle_increment[i], *args)
        assert same_bits(out.ranges[i], want), f"scan {i}\n{out.ranges[i]}\n{want}\n{batch.ranges[i]}"
    return out


def random_ranges(rng, n, beams, special=0.08):
    """Walls with noise, depth edges (the shadows' prey) and special values."""
    walls = rng.uniform(0.5, 5.0, (n, 1)) + np.cumsum(rng.choice([0.0] * 8 + [1.5, -1.5], (n, beams)), axis=1)
    r = np.abs(walls) + rng.normal(0, 0.02, (n, beams))
    r = np.where(rng.random((n, beams)) < special, rng.choice(SPECIAL, (n, beams)), r)
    return r.astype(np.float32)


# --- values ---


def test_mixed_pixel_by_hand():
    # A point halfway between a near wall and a far one, 1 degree apart: seen at a grazing angle.
    r = [2.0, 2.0, 2.0, 3.5, 5.0, 5.0, 5.0]
    out = shadows(min_angle=10, max_angle=170, window=1, neighbors=1).update(batch_of(r, math.radians(1)), None)
    # 2.0 at index 2 sees 3.5 at a grazing angle: 3.5 (farther, within 1) goes; 3.5 sees 5.0: 5.0 (index 4) goes.
    np.testing.assert_array_equal(out.ranges[0], np.float32([2.0, 2.0, 2.0, np.nan, np.nan, 5.0, 5.0]))


def test_neighbors_zero_removes_nothing_unless_the_start_goes():
    r = [2.0, 2.0, 2.0, 3.5, 5.0, 5.0, 5.0]
    kept = shadows(min_angle=10, max_angle=170, window=1).update(batch_of(r, math.radians(1)), None)
    assert same_bits(kept.ranges[0], np.float32(r))
    gone = shadows(min_angle=10, max_angle=170, window=1, remove_shadow_start_point="true").update(
        batch_of(r, math.radians(1)), None
    )
    # 2.0, 3.5 and 5.0 each see a neighbour across the gap at a grazing angle: all three are starts.
    assert np.isnan(gone.ranges[0]).tolist() == [False, False, True, True, True, False, False]


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
@pytest.mark.parametrize("window, neighbors", [(1, 0), (1, 1), (2, 3), (3, 5), (4, 6), (3, 7), (2, 20)])
def test_random_scans_match_the_cpp(flavour, window, neighbors):
    rng = np.random.default_rng(window * 100 + neighbors)
    batch = batch_of(random_ranges(rng, 6, 60), math.radians(0.5))
    check_against_cpp(batch, flavour, window=window, neighbors=neighbors)
    check_against_cpp(batch, flavour, window=window, neighbors=neighbors, remove_shadow_start_point=True)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
@pytest.mark.parametrize("angles", [(0, 180), (0, 90), (90, 90), (90, 180), (5, 175), (30, 100), (1e-300, 180)])
def test_angle_limits(flavour, angles):
    rng = np.random.default_rng(int(angles[0] + angles[1]))
    batch = batch_of(random_ranges(rng, 4, 40), math.radians(2))
    check_against_cpp(batch, flavour, min_angle=angles[0], max_angle=angles[1], window=2, neighbors=2)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_clockwise_zero_and_per_scan_increments(flavour):
    rng = np.random.default_rng(4)
    batch = batch_of(random_ranges(rng, 7, 40))
    batch.angle_increment[:] = np.float32([-0.01, 0.01, 0.0, -0.0, 0.3, -0.0043633, np.nan])
    check_against_cpp(batch, flavour, window=3, neighbors=2)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_increments_an_ulp_apart(flavour):
    """Scans whose increments differ by ulps: sines differ while cosines agree (one table column per beam)."""
    rng = np.random.default_rng(14)
    batch = batch_of(random_ranges(rng, 6, 30))
    batch.angle_increment[:] = np.float32(0.01) + np.arange(6, dtype=np.float32) * np.float32(1e-9)
    assert len(set(batch.angle_increment.tolist())) > 1
    check_against_cpp(batch, flavour, window=2, neighbors=1)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_tiny_scans_and_big_windows(flavour):
    for beams in (0, 1, 2, 3, 5):
        batch = batch_of(random_ranges(np.random.default_rng(beams), 3, beams, special=0.3))
        for window in (0, 1, 4, 10):
            check_against_cpp(batch, flavour, window=window, neighbors=3, remove_shadow_start_point=True)


def _counting_libm(monkeypatch) -> list[str]:
    """Count the C library calls the filters make (libm's table of functions, wrapped)."""
    from scanbatch.filters.kernels import libm

    calls: list[str] = []
    for name, function in list(libm._FUNCTIONS.items()):
        monkeypatch.setitem(libm._FUNCTIONS, name, lambda x, f=function, n=name: calls.append(n) or f(x))
    return calls


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_windows_longer_than_the_scan(flavour):
    """Offsets past the scan pair with nothing; Noetic's angles still come from sums over the whole window."""
    rng = np.random.default_rng(21)
    batch = batch_of(random_ranges(rng, 2, 30), math.radians(0.7))
    check_against_cpp(batch, flavour, window=20000, neighbors=3)
    long, short = shadows(flavour, min_angle=10, max_angle=170, window=20000), shadows(flavour, **_SHORT)
    tables_long, tables_short = long._geometry(batch.angle_increment, 29), short._geometry(batch.angle_increment, 29)
    drifted = not all(same_bits(a, b) for a, b in zip(tables_long, tables_short))
    assert drifted == (flavour == ROS1)  # 20000 float additions move Noetic's angles; ROS 2's are y * inc


_SHORT = {"min_angle": 10, "max_angle": 170, "window": 29}


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_a_huge_window_costs_what_the_scan_needs(flavour, monkeypatch):
    """window: 1000000 on 40-beam scans: 78 offsets and 158 C calls, not 2 million of each."""
    from scanbatch.filters.kernels import pairs

    rng = np.random.default_rng(22)
    batch = batch_of(random_ranges(rng, 3, 40), math.radians(1))
    offsets = []
    real_pair = pairs.pair
    monkeypatch.setattr(pairs, "pair", lambda y, size: offsets.append(y) or real_pair(y, size))
    f = shadows(flavour, min_angle=10, max_angle=170, window=1000000, remove_shadow_start_point="true")
    calls = _counting_libm(monkeypatch)
    out = f.update(batch, None)
    assert len(calls) <= 2 * 79 and len(offsets) == 78  # sinf and cosf of offsets -39..39; pairs +-1..39
    assert np.isnan(out.ranges).any()
    if flavour == ROS2:  # y * inc does not depend on the window: the same as the longest useful one
        want = shadows(flavour, min_angle=10, max_angle=170, window=39, remove_shadow_start_point="true")
        want = want.update(batch, None)
        assert same_bits(out.ranges, want.ranges)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_tables_are_kept_per_increment(flavour, monkeypatch):
    """Scans whose increment varies (rplidar without angle compensation): no C call once each one is known."""
    rng = np.random.default_rng(23)
    f = shadows(flavour, min_angle=10, max_angle=170, window=3, neighbors=2)
    incs = np.float32(math.radians(0.5)) * np.float32([1.0, 1.001, 1.002, 1.003])
    calls = _counting_libm(monkeypatch)
    for round_ in range(3):
        batch = batch_of(random_ranges(rng, 8, 50))
        batch.angle_increment[:] = incs[rng.integers(0, 4, 8)]
        batch.angle_increment[:4] = incs  # every increment in every batch
        out = f.update(batch, None)
        assert (0 < len(calls) <= 4 * 2 * 7) if round_ == 0 else not calls  # sinf, cosf of 7 angles of 4 increments
        calls.clear()
        p = (10, 170, 3, 2, False)
        oracle = noetic_shadows if flavour == ROS1 else ros2_shadows
        for i in range(len(batch)):
            assert same_bits(out.ranges[i], oracle(batch.ranges[i], batch.angle_increment[i], *p))


def test_thresholds_to_the_ulp():
    """Neighbours placed so the tangent sits on tan(min_angle) and tan(max_angle), moved by ulps."""
    rng = np.random.default_rng(9)
    inc = np.float32(math.radians(0.25))
    rows = []
    for target in (math.tan(math.radians(10)), -math.tan(math.radians(10))):  # min_angle 10, max_angle 170
        for r1 in rng.uniform(0.5, 4.0, 12).astype(np.float32):
            # tangent = r2 sin / (r1 - r2 cos)  =>  r2 = t r1 / (sin + t cos), for the neighbour one beam on
            r2 = np.float32(target * r1 / (math.sin(inc) + target * math.cos(inc)))
            for step in range(-3, 4):
                v = r2
                for _ in range(abs(step)):
                    v = np.nextafter(v, np.float32(np.inf) if step > 0 else np.float32(0))
                rows.append([r1, v, np.float32(r1 * 3), np.float32(r1)])
    for flavour in (ROS1, ROS2):
        out = check_against_cpp(batch_of(rows, inc), flavour, window=1, neighbors=2)
        assert 0 < np.isnan(out.ranges).sum() < out.ranges.size  # some on each side


def verdicts(r1, r2, s, co, low, high) -> np.ndarray:
    """is_shadow over float32 arrays (numpy float32 arithmetic is the C++ float arithmetic)."""
    with np.errstate(all="ignore"):
        t = np.abs(r2 * s) / (r1 - r2 * co)
        return np.where(t > 0, t < low, t > high)


def pairs_near(rng, s, co, target, count=3000, steps=6):
    """Pairs (r1, r2) whose tangent is about ``target``, r2 stepped ulp by ulp across it."""
    r1 = rng.uniform(0.5, 4.0, count).astype(np.float32)
    r2 = (target * r1 / (float(s) + target * float(co))).astype(np.float32)
    found, up, down = [r2], r2, r2
    for _ in range(steps):
        up, down = np.nextafter(up, np.float32(np.inf)), np.nextafter(down, np.float32(0))
        found += [up, down]
    return np.tile(r1, 2 * steps + 1), np.concatenate(found)


def two_beam_scans(r1, r2) -> np.ndarray:
    return np.stack([r1, r2, np.full_like(r1, NAN), np.full_like(r1, NAN)], axis=1)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_tangent_exactly_on_the_limits(flavour):
    """Tangents equal to tanf(min_angle) or -tanf(max_angle) are not shadows (strict comparisons)."""
    rng = np.random.default_rng(8)
    inc = np.float32(math.radians(0.5))
    s, co = np.float32(abs(c("sinf", inc))), c("cosf", inc)
    low, high = tangents(15, 154)
    rows = []
    for target in (low, high):
        r1, r2 = pairs_near(rng, s, co, float(target))
        with np.errstate(all="ignore"):
            exact = np.abs(r2 * s) / (r1 - r2 * co) == target
        assert exact.any()
        rows.append(two_beam_scans(r1[exact][:20], r2[exact][:20]))
    out = check_against_cpp(
        batch_of(np.concatenate(rows), inc), flavour, min_angle=15, max_angle=154, remove_shadow_start_point=True
    )
    assert not np.isnan(out.ranges[:, 0]).any()  # beam 0 sees beam 1 exactly on a limit: no shadow


def test_tables_are_the_c_functions():
    """sinf/cosf from the C library: with numpy's float32 functions some threshold pairs flip."""
    rng = np.random.default_rng(6)
    incs = rng.uniform(0.001, 0.1, 400).astype(np.float32)
    low, high = tangents(15, 154)  # numpy 2.4's float32 tan agrees with tanf on whole degrees: only sin/cos flip
    rows, incs_used = [], []
    for name, differs in (
        ("sin", lambda a: np.abs(np.sin(a)) != abs(c("sinf", a))),
        ("cos", lambda a: np.cos(a) != c("cosf", a)),
    ):
        inc = next(a for a in incs if differs(a))
        s, co = np.float32(abs(c("sinf", inc))), c("cosf", inc)
        alt_s = np.float32(np.abs(np.sin(inc))) if name == "sin" else s
        alt_c = np.float32(np.cos(inc)) if name == "cos" else co
        for target in (low, high):
            r1, r2 = pairs_near(rng, s, co, float(target))
            flip = verdicts(r1, r2, s, co, low, high) != verdicts(r1, r2, alt_s, alt_c, low, high)
            assert flip.any(), name
            rows.append(two_beam_scans(r1[flip][:5], r2[flip][:5]))
            incs_used += [inc] * len(rows[-1])
    batch = batch_of(np.concatenate(rows))
    batch.angle_increment[:] = incs_used
    for flavour in (ROS1, ROS2):
        check_against_cpp(batch, flavour, min_angle=15, max_angle=154, remove_shadow_start_point=True)


def test_flavours_differ_by_the_accumulated_angle():
    """Noetic's table angle -w*inc + inc + ... differs by ulps from y*inc (ROS 2): a threshold case flips."""
    rng = np.random.default_rng(12)
    window = 4
    low, _ = tangents(10, 170)
    found = None
    for inc in rng.uniform(0.001, 0.05, 500).astype(np.float32):
        angle = np.float32(np.float32(-window) * inc)
        accumulated = []
        for _ in range(2 * window + 1):
            accumulated.append(angle)
            angle = np.float32(angle + inc)
        for y in range(-window, window + 1):
            direct = np.float32(np.float32(y) * inc)
            a = accumulated[y + window]
            s1, c1 = np.float32(abs(c("sinf", a))), c("cosf", a)
            s2, c2 = np.float32(abs(c("sinf", direct))), c("cosf", direct)
            if y == 0 or (s1, c1) == (s2, c2):
                continue
            for r1 in np.float32(rng.uniform(1.0, 3.0, 200)):
                r2 = np.float32(low * r1 / (s1 + low * c1))
                for k in range(-6, 7):
                    v = r2
                    for _ in range(abs(k)):
                        v = np.nextafter(v, np.float32(np.inf) if k > 0 else np.float32(0))
                    if is_shadow(r1, v, s1, c1, *tangents(10, 170)) != is_shadow(r1, v, s2, c2, *tangents(10, 170)):
                        found = (inc, y, r1, v)
                        break
                if found:
                    break
            if found:
                break
        if found:
            break
    assert found, "no differing case found"
    inc, y, r1, r2 = found
    ranges = np.full(2 * window + 2, NAN)  # NaN neighbours never make a shadow
    i = window if y > 0 else window + 1
    ranges[i], ranges[i + y] = r1, r2
    noetic = check_against_cpp(batch_of(ranges, inc), ROS1, window=window, neighbors=0, remove_shadow_start_point=True)
    ros2 = check_against_cpp(batch_of(ranges, inc), ROS2, window=window, neighbors=0, remove_shadow_start_point=True)
    assert np.isnan(noetic.ranges[0, i]) != np.isnan(ros2.ranges[0, i])


def test_never_writes_its_input():
    batch = batch_of(random_ranges(np.random.default_rng(1), 4, 50))
    before = batch.ranges.copy()
    shadows(min_angle=10, max_angle=170, window=2, neighbors=3).update(batch, None)
    shadows(min_angle=10, max_angle=170, window=2, neighbors=9).update(batch, None)
    assert same_bits(batch.ranges, before)


# --- parameters ---


def test_defaults():
    p = shadows(min_angle=10, max_angle=170, window=1).params
    assert (p.neighbors, p.remove_shadow_start_point) == (0, False)
    assert shadows(ROS2, min_angle=10, max_angle=170, window=1).params.neighbors == 0


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
@pytest.mark.parametrize(
    "params, message",
    [
        ({"max_angle": 170, "window": 1}, "needs parameter 'min_angle'"),
        ({"min_angle": 10, "window": 1}, "needs parameter 'max_angle'"),
        ({"min_angle": 10, "max_angle": 170}, "needs parameter 'window'"),
        ({"min_angle": 10, "max_angle": 170, "window": 1.0}, "'window' must be an integer"),
        ({"min_angle": ".nan", "max_angle": 170, "window": 1}, "'min_angle' must be between"),
        ({"min_angle": 10, "max_angle": 170, "window": 2 * 10**9}, "window 2000000000 is more than 1048576 beams"),
        ({"min_angle": 10, "max_angle": 170, "window": 1, "neighbors": 2.0}, "'neighbors' must be an integer"),
        ({"min_angle": 10, "max_angle": 170, "window": 1, "remove_shadow_start_point": 1}, "true or false"),
    ],
)
def test_bad_parameters_are_refused(flavour, params, message):
    with pytest.raises(ScanbatchError, match=message) as err:
        shadows(flavour, **params)
    assert "chain.yaml:2" in str(err.value) and "'sh'" in str(err.value)


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
@pytest.mark.parametrize(
    "given, taken",
    [
        ({"min_angle": -5, "max_angle": 200}, {"min_angle": 0.0, "max_angle": 180.0}),
        ({"min_angle": 91.5, "max_angle": 89}, {"min_angle": 90.0, "max_angle": 90.0}),
        ({"min_angle": "-.inf", "max_angle": ".inf"}, {"min_angle": 0.0, "max_angle": 180.0}),
        ({"window": -3, "neighbors": -2}, {"window": 0, "neighbors": 0}),
    ],
)
def test_values_the_cpp_clamps_are_clamped_with_a_warning(flavour, given, taken):
    """ScanShadowsFilter::configure forces min_angle into [0, 90] and max_angle into [90, 180] and runs; a
    negative window or neighbors compares or removes nothing, as 0 does. Each is taken so, with a warning."""
    params = {"min_angle": 10.0, "max_angle": 170.0, "window": 2, "neighbors": 2} | given
    with collected() as notes:
        filt = shadows(flavour, remove_shadow_start_point="true", **params)
    assert {k: getattr(filt.params, k) for k in taken} == taken
    assert len(notes) == len(given)
    for name in given:
        assert any(f"filter 'sh': {name} " in n and f"is taken as {taken[name]!r}" in n for n in notes), notes
    # the transcribed C++ loops, given the clamped angles (configure's) and the window and neighbors as written
    batch = batch_of(random_ranges(np.random.default_rng(5), 4, 40), math.radians(2))
    out = filt.update(batch, None)
    oracle = noetic_shadows if flavour == ROS1 else ros2_shadows
    args = (filt.params.min_angle, filt.params.max_angle, params["window"], params["neighbors"], True)
    for i in range(len(batch)):
        assert same_bits(out.ranges[i], oracle(batch.ranges[i], batch.angle_increment[i], *args))
    assert filt.params.window == 0 or not same_bits(out.ranges, batch.ranges)


def test_an_integer_angle_is_refused_in_a_ros2_chain():
    text = (
        "n:\n  ros__parameters:\n    filter1:\n      name: sh\n      type: laser_filters/ScanShadowsFilter\n"
        "      params: {min_angle: 10, max_angle: 170.0, window: 1}\n"
    )
    with pytest.raises(ScanbatchError, match=r"c.yaml:6: .*'min_angle' must be a double .* \(write 10.0"):
        FilterChain(parse_chain(text, "c.yaml"))
    assert FilterChain(parse_chain(text.replace("10,", "10.0,"), "c.yaml")).stages[0][0].params.min_angle == 10.0


# --- through the CLI ---


@pytest.mark.parametrize("family, detail", [("mcap", "cdr"), ("rosbag1", "none")])
def test_cli_chain_with_speckle(tmp_path, run_cli, family, detail):
    from test_speckle import cpp_speckle

    rng = np.random.default_rng(21)
    ranges = random_ranges(rng, 5, 80)
    inc = float(np.float32(math.radians(0.5)))
    scans = [Scan(ranges=r.tolist(), angle_increment=inc, sec=100 + i) for i, r in enumerate(ranges)]
    source = write_recording(tmp_path / ("in.mcap" if family == "mcap" else "in.bag"), family, detail, scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text(
        "scan_filter_chain:\n"
        "- {name: speckle, type: laser_filters/LaserScanSpeckleFilter, params: {filter_type: 0, max_range: 4.0, "
        "max_range_difference: 0.2, filter_window: 2}}\n"
        "- {name: shadows, type: laser_filters/ScanShadowsFilter, params: {min_angle: 10, max_angle: 170, window: 3, "
        "neighbors: 2, remove_shadow_start_point: true}}\n"
    )
    output = tmp_path / ("out.mcap" if family == "mcap" else "out.bag")
    result = run_cli("filter", source, output, "--chain", chain, "--quiet")
    assert result.exit_code == 0, result.output
    got = output_scans(output, family, detail)
    assert len(got) == 5
    for (_, scan), r in zip(got, ranges):
        want = noetic_shadows(cpp_speckle(r, np.float32(inc), 0, 4.0, 0.2, 2), inc, 10, 170, 3, 2, True)
        assert same_bits(np.asarray(scan.ranges, np.float32), want)


def test_cli_clamped_angles_run_as_noetic_with_a_warning_and_strict_refuses(tmp_path, run_cli):
    """The issue's case: Noetic clamps min_angle -5 to 0 and max_angle 200 to 180 and runs."""
    rng = np.random.default_rng(8)
    ranges = random_ranges(rng, 4, 60)
    inc = float(np.float32(math.radians(1.0)))
    scans = [Scan(ranges=r.tolist(), angle_increment=inc, sec=100 + i) for i, r in enumerate(ranges)]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text(
        "scan_filter_chain:\n- {name: shadows, type: laser_filters/ScanShadowsFilter, params: {min_angle: -5, "
        "max_angle: 200, window: 2, neighbors: 3}}\n"
    )
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain)
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.stderr.splitlines() if line.startswith("scanbatch: warning:")]
    assert warnings == [
        f"scanbatch: warning: {chain}:2: filter 'shadows': min_angle -5 is taken as 0.0: the C++ clamps min_angle "
        "into [0, 90]",
        f"scanbatch: warning: {chain}:2: filter 'shadows': max_angle 200 is taken as 180.0: the C++ clamps "
        "max_angle into [90, 180]",
    ]
    in_json = run_cli("filter", source, tmp_path / "json.mcap", "--chain", chain, "--json")
    assert json.loads(in_json.stdout)["warnings"] == [w.removeprefix("scanbatch: warning: ") for w in warnings]
    got = output_scans(output, "mcap", "cdr")
    assert len(got) == 4
    for (_, scan), r in zip(got, ranges):
        assert same_bits(np.asarray(scan.ranges, np.float32), noetic_shadows(r, inc, 0.0, 180.0, 2, 3))
    result = run_cli("filter", source, tmp_path / "strict.mcap", "--chain", chain, "--strict")
    assert result.exit_code == 2 and not (tmp_path / "strict.mcap").exists()
    assert result.stderr.strip().splitlines() == [
        f"scanbatch: error: {chain}:2: filter 'shadows': min_angle -5 is taken as 0.0: the C++ clamps min_angle "
        "into [0, 90] (refused: --strict; 1 more warning)"
    ]
    assert run_cli("check", chain, "--strict").exit_code == 2
    checked = run_cli("check", chain)
    assert checked.exit_code == 0 and "min_angle: 0.0\n" in checked.stdout and "max_angle: 180.0\n" in checked.stdout


def test_cli_window_as_double_exits_2(tmp_path, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", [Scan(ranges=[1.0, 2.0, 3.0])])
    chain = tmp_path / "chain.yaml"
    params = "{min_angle: 10, max_angle: 170, window: 1.0}"
    chain.write_text(f"- name: shadows\n  type: laser_filters/ScanShadowsFilter\n  params: {params}\n")
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain)
    assert result.exit_code == 2
    message = result.stderr.strip()
    assert "\n" not in message and "chain.yaml:3" in message and "window" in message and "write 1" in message
    assert not (tmp_path / "out.mcap").exists()


@pytest.mark.parametrize("flavour", [ROS1, ROS2])
def test_batching_does_not_change_results(flavour):
    """Several blocks of scans at once == one scan at a time == the C++ (on a sample)."""
    from scanbatch.simulate import simulate_scans

    batch = simulate_scans(70, 1081, fov=math.radians(270))
    f = shadows(flavour, min_angle=10, max_angle=170, window=3, neighbors=2)
    whole = f.update(batch, None).ranges
    for i in (0, 29, 30, 69):
        assert same_bits(whole[i], f.update(batch.select(np.array([i])), None).ranges[0])
    oracle = noetic_shadows if flavour == ROS1 else ros2_shadows
    assert same_bits(whole[30], oracle(batch.ranges[30], batch.angle_increment[30], 10, 170, 3, 2))
    assert np.isnan(whole).sum() > np.isnan(batch.ranges).sum()
