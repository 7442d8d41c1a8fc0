"""LaserScanAngularBoundsFilter and LaserScanAngularBoundsFilterInPlace against a plain-Python C++ oracle."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from angular_oracle import assert_same, batch_of, bits, bounds, check_parity_bits, f32, in_place, scan
from conftest import PARITY

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.filters.registry import build_filter
from scanbatch.filters.spec import FilterSpec

BOUNDS = "laser_filters/LaserScanAngularBoundsFilter"
IN_PLACE = "laser_filters/LaserScanAngularBoundsFilterInPlace"


def make(type_name: str, flavour: str = "ros1", **params):
    return build_filter(FilterSpec("f", type_name, params, True, "chain.yaml", 1), flavour)


def run(filt, scans):
    """The filter's runs over one batch of ``scans`` (always a list)."""
    out = filt.update(batch_of(scans), FilterContext())
    return out if isinstance(out, list) else [out]


def check_bounds(scans, lower, upper, flavour="ros1"):
    runs = run(make(BOUNDS, flavour, lower_angle=lower, upper_angle=upper), scans)
    assert sum(len(r) for r in runs) == len(scans)
    j = 0
    for part in runs:
        for row in range(len(part)):
            want = bounds(scans[j], lower, upper, flavour)
            assert bool(part.ok[row]) == (not want.failed), f"scan {j}"
            if not want.failed:
                assert_same(part, row, want, f"scan {j} ({lower}, {upper}, {flavour})")
            j += 1
    return runs


# --- the copying filter ---------------------------------------------------------------------------------------


def test_counter_clockwise_cut_values():
    # angles -1, -0.5, 0, 0.5, 1: keep from the first >= -0.6 until the next angle would pass 0.6
    runs = check_bounds([scan([1, 2, 3, 4, 5], [10, 20, 30, 40, 50])], -0.6, 0.6)
    assert runs[0].ranges.tolist() == [[2, 3, 4]]
    assert runs[0].intensities.tolist() == [[20, 30, 40]]
    assert (runs[0].angle_min[0], runs[0].angle_max[0]) == (-0.5, 0.5)


def test_angle_max_is_one_increment_past_the_end_when_nothing_stops_the_loop():
    runs = check_bounds([scan([1, 2, 3])], -5.0, 5.0)  # angles -1, -0.5, 0
    assert runs[0].ranges.tolist() == [[1, 2, 3]]
    assert runs[0].angle_max[0] == np.float32(0.5)


@pytest.mark.parametrize("flavour", ["ros1", "ros2"])
def test_clockwise(flavour):
    s = scan([1, 2, 3, 4, 5, 6], angle_min=1.25, angle_increment=-0.5)  # 1.25 .. -1.25
    runs = check_bounds([s], -0.8, 0.8, flavour)
    if flavour == "ros1":  # Noetic's mirrored branch: skip while > upper, stop when the next is < lower
        assert runs[0].ranges.tolist() == [[2, 3, 4, 5]]
        assert (runs[0].angle_min[0], runs[0].angle_max[0]) == (0.75, -0.75)
    else:  # ROS 2: no clockwise branch; 1.25 >= lower is kept and the next angle never exceeds upper
        assert runs[0].ranges.tolist() == [[1, 2, 3, 4, 5, 6]]


def test_ros2_clockwise_usually_keeps_one_beam():
    s = scan([1, 2, 3, 4, 5, 6], angle_min=3.0, angle_increment=-0.5)  # 3.0 .. 0.5
    two = check_bounds([s], -0.8, 0.8, "ros2")[0]  # 3.0 >= lower is kept, and 2.5 > upper stops the loop
    assert two.ranges.tolist() == [[1]] and two.angle_min[0] == two.angle_max[0] == 3.0
    one = check_bounds([s], -0.8, 0.8, "ros1")[0]  # skips down to 0.5, then runs off the end
    assert one.ranges.tolist() == [[6]] and (one.angle_min[0], one.angle_max[0]) == (0.5, 0.0)


def test_one_beam_and_empty_scans():
    runs = check_bounds([scan([7.0], [1.0], angle_min=0.0, angle_increment=0.1)], -1, 1)
    assert runs[0].ranges.tolist() == [[7.0]]
    assert runs[0].angle_max[0] == np.float32(0.1)  # as the parity vector angbounds_exact_boundary
    runs = check_bounds([scan([], angle_min=0.3)], -1, 1)
    assert runs[0].ranges.shape == (1, 0) and runs[0].angle_min[0] == runs[0].angle_max[0] == np.float32(0.3)


def test_nothing_selected_moves_angles_and_stamp_by_every_beam():
    s = scan([1, 2, 3, 4], [1, 2, 3, 4], angle_min=-0.2, angle_increment=0.1, time_increment=0.001)
    runs = check_bounds([s], 5.0, 6.0)
    out = runs[0]
    assert out.ranges.shape == (1, 0) and out.intensities.shape == (1, 0)
    assert out.angle_min[0] == out.angle_max[0] == np.float32(-0.2 + 4 * np.float64(np.float32(0.1)))
    assert (out.stamp_sec[0], out.stamp_nsec[0]) == (100, 4_000_000)


def test_exact_boundaries_are_inclusive_at_lower_and_stop_strictly_above_upper():
    # angles are exact binary fractions: -0.5 + k * 0.125
    s = scan(list(range(1, 10)), angle_min=-0.5, angle_increment=0.125)
    runs = check_bounds([s], -0.25, 0.25)
    assert runs[0].ranges.tolist() == [[3, 4, 5, 6, 7]]


def test_stamp_rounding_differs_between_noetic_and_ros2():
    """time_increment 1e-4f is 9.99999974737875e-05 s: ros::Duration rounds it to 100000 ns, rclcpp truncates."""
    s = scan(list(range(10)), angle_min=0.0, angle_increment=0.1, time_increment=1e-4, sec=100, nsec=999_900_000)
    one = check_bounds([s], 0.35, 10.0, "ros1")[0]  # skips 4 beams
    assert (one.stamp_sec[0], one.stamp_nsec[0]) == (101, 300_000)
    two = check_bounds([s], 0.35, 10.0, "ros2")[0]
    assert (two.stamp_sec[0], two.stamp_nsec[0]) == (101, 299_996)


@pytest.mark.parametrize("time_increment", [math.nan, math.inf, 3e9])
def test_a_stamp_the_cpp_cannot_compute_fails_the_scan(time_increment):
    s = scan([1, 2, 3], angle_min=0.0, angle_increment=0.5, time_increment=time_increment)
    for flavour in ("ros1", "ros2"):
        runs = check_bounds([s], 0.7, 10.0, flavour)  # skips two beams
        if flavour == "ros1" or not math.isfinite(time_increment):
            assert not runs[0].ok[0]
    # nothing skipped: no Duration is ever built, the scan passes
    assert check_bounds([s], -1.0, 10.0)[0].ok[0]


def test_negative_time_increment_before_the_epoch_fails_in_noetic():
    s = scan([1, 2, 3], angle_min=0.0, angle_increment=0.5, time_increment=-1.0, sec=1)
    assert not check_bounds([s], 0.7, 10.0, "ros1")[0].ok[0]
    assert check_bounds([s], 0.7, 10.0, "ros2")[0].ok[0]  # rclcpp::Time goes negative silently


@pytest.mark.parametrize("k", [0, 2, 4, 6, 9])
def test_short_and_long_intensities(k):
    s = scan(list(range(1, 7)), [10.0 * (i + 1) for i in range(k)], angle_min=0.0, angle_increment=0.1)
    out = check_bounds([s], 0.25, 10.0)[0]  # keeps beams 3..5
    want = {0: [], 2: [0.0, 0.0], 4: [40.0, 0.0, 0.0], 6: [40.0, 50.0, 60.0], 9: [40.0, 50.0, 60.0]}[k]
    # k < 3: k values, none of whose beams exist; k = 4: 3 values, input beams 4 and 5 have none (0, not stale)
    assert out.intensities.tolist() == [want]


def test_scans_with_different_angle_min_come_back_as_ordered_runs():
    scans = [scan([1, 2, 3, 4, 5], angle_min=a) for a in (-1.0, -1.0, -0.5, -1.0, -1.0)]
    runs = check_bounds(scans, -0.6, 0.6)  # -1.0 keeps beams 1..3, -0.5 keeps beams 0..2: 3 beams each
    assert [len(r) for r in runs] == [5]  # runs split only where the kept count changes
    assert runs[0].ranges.tolist() == [[2, 3, 4]] * 2 + [[1, 2, 3]] + [[2, 3, 4]] * 2
    runs = check_bounds([scan([1, 2, 3, 4, 5], angle_min=a) for a in (-1.0, -0.9, -1.0)], -0.6, 0.6)
    assert [r.index.tolist() for r in runs] == [[0], [1], [2]]
    assert [r.ranges.shape[1] for r in runs] == [3, 2, 3]
    assert all(r.ranges.flags.c_contiguous and r.intensities.flags.c_contiguous for r in runs)


def test_random_scans_match_the_cpp_loop_bit_for_bit():
    rng = np.random.default_rng(7)
    for _ in range(120):
        beams = int(rng.integers(0, 30))
        k = int(rng.choice([0, beams, max(beams - 3, 0), beams + 2]))
        scans = []
        for _ in range(int(rng.integers(1, 5))):
            inc = float(rng.choice([rng.uniform(0.005, 0.3), -rng.uniform(0.005, 0.3), 0.0, -0.0, math.nan]))
            scans.append(
                scan(
                    rng.uniform(0, 10, beams),
                    rng.uniform(0, 1000, k),
                    angle_min=float(rng.choice([rng.uniform(-3.5, 3.5), -3.1415927, 0.0, math.nan])),
                    angle_increment=inc,
                    time_increment=float(rng.choice([0.0, 1e-4, 2.5e-5, rng.uniform(0, 1e-3)])),
                    sec=int(rng.integers(0, 2**31)),
                    nsec=int(rng.integers(0, 10**9)),
                )
            )
        a = scans[0]
        angles = np.add.accumulate([np.float64(a["angle_min"])] + [np.float64(a["angle_increment"])] * beams)
        lower, upper = sorted(rng.uniform(-4, 4, 2)) if rng.random() < 0.8 else rng.uniform(-4, 4, 2)
        if beams and rng.random() < 0.5:  # a bound exactly on a beam angle
            lower = float(angles[rng.integers(0, beams)])
        for flavour in ("ros1", "ros2"):
            check_bounds(scans, float(lower), float(upper), flavour)


def test_missing_bound_is_refused():
    with pytest.raises(ScanbatchError, match="needs parameter 'upper_angle'"):
        make(BOUNDS, lower_angle=-0.5)
    with pytest.raises(ScanbatchError, match="has no parameter 'intervals'"):
        make(BOUNDS, lower_angle=-0.5, upper_angle=0.5, intervals=[[0, 1]])


# --- the in-place filter ---------------------------------------------------------------------------------------


def check_in_place(scans, lower, upper, flavour="ros1", **params):
    filt = make(IN_PLACE, flavour, lower_angle=lower, upper_angle=upper, **params)
    out = filt.update(batch_of(scans), FilterContext())
    for j, s in enumerate(scans):
        assert_same(out, j, in_place(s, lower, upper, params.get("replacement_value")), f"scan {j}")
    return out


def test_in_place_values():
    s = scan([1, math.nan, 3, math.inf, 5], [1, 2, 3, 4, 5], angle_min=-1.0, angle_increment=0.5)
    out = check_in_place([s], -0.75, 0.5)  # angles -0.5 and 0 are strictly inside
    assert bits(out.ranges[0]) == bits([1, 11, 11, math.inf, 5])
    assert out.intensities.tolist() == [[1, 0, 0, 4, 5]]


def test_in_place_exact_and_reversed_bounds():
    s = scan([1, 2, 3, 4, 5], angle_min=-0.5, angle_increment=0.25)  # -0.5 -0.25 0 0.25 0.5
    assert check_in_place([s], -0.25, 0.25).ranges.tolist() == [[1, 2, 11, 4, 5]]  # strict at both ends
    assert check_in_place([s], 0.25, -0.25).ranges.tolist() == [[1, 2, 3, 4, 5]]  # reversed: nothing


def test_in_place_random_scans_match_the_cpp_loop():
    rng = np.random.default_rng(3)
    for _ in range(60):
        beams = int(rng.integers(0, 25))
        k = int(rng.choice([0, beams, max(beams - 4, 0), beams + 3]))
        scans = [
            scan(
                rng.uniform(-1, 20, beams),
                rng.uniform(0, 100, k),
                angle_min=float(rng.uniform(-3.5, 3.5)),
                angle_increment=float(rng.choice([0.1, -0.1, rng.uniform(-0.3, 0.3)])),
                range_max=float(rng.choice([10.0, 30.0, 16777216.0])),
            )
            for _ in range(int(rng.integers(1, 4)))
        ]
        lower, upper = rng.uniform(-4, 4, 2)
        check_in_place(scans, float(lower), float(upper))
        check_in_place(scans, float(lower), float(upper), replacement_value=-1.5)


def test_replacement_value_and_replace_with_nan():
    s = scan([1, 2, 3], [1, 2, 3], angle_min=-0.5, angle_increment=0.5)
    out = check_in_place([s], -0.1, 0.1, replacement_value=math.inf)
    assert out.ranges.tolist() == [[1, math.inf, 3]] and out.intensities.tolist() == [[1, 0, 3]]
    out = make(IN_PLACE, "ros2", lower_angle=-0.1, upper_angle=0.1, replace_with_nan=True).update(
        batch_of([s]), FilterContext()
    )
    assert bits(out.ranges[0]) == bits([1, math.nan, 3]) and out.intensities.tolist() == [[1, 0, 3]]
    with pytest.raises(ScanbatchError, match="exists only in the ROS 2"):
        make(IN_PLACE, "ros1", lower_angle=-0.1, upper_angle=0.1, replace_with_nan=True)
    with pytest.raises(ScanbatchError, match="either replace_with_nan or replacement_value"):
        make(IN_PLACE, "ros2", lower_angle=0.0, upper_angle=1.0, replace_with_nan=True, replacement_value=0.0)


def test_intervals():
    s = scan(list(range(1, 9)), angle_min=0.0, angle_increment=0.5)  # 0 .. 3.5
    filt = make(IN_PLACE, intervals=[[0, 0.75], [2, 3.2]])
    out = filt.update(batch_of([s]), FilterContext())
    assert out.ranges.tolist() == [[1, 11, 3, 4, 5, 11, 11, 8]]
    one = make(IN_PLACE, lower_angle=0, upper_angle=0.75).update(batch_of([s]), FilterContext())
    two = make(IN_PLACE, lower_angle=2, upper_angle=3.2).update(one, FilterContext())
    assert bits(two.ranges) == bits(out.ranges)  # the same as two chained filters


def test_many_intervals_in_one_filter():
    """More spans than clear_spans takes: the general mask path, still equal to one filter per span."""
    rng = np.random.default_rng(2)
    s = scan(rng.uniform(0, 9, 400), rng.uniform(0, 9, 390), angle_min=-3.0, angle_increment=0.015)
    edges = np.sort(rng.uniform(-3.2, 3.2, 60))
    spans = [[float(a), float(b)] for a, b in zip(edges[::2], edges[1::2])]
    got = make(IN_PLACE, intervals=spans).update(batch_of([s]), FilterContext())
    want = batch_of([s])
    for lower, upper in spans:
        want = make(IN_PLACE, lower_angle=lower, upper_angle=upper).update(want, FilterContext())
    assert bits(got.ranges) == bits(want.ranges) and bits(got.intensities) == bits(want.intensities)
    assert (got.ranges == np.float32(11)).sum() > 100


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"intervals": [[0, 1]], "lower_angle": 0}, "either lower_angle and upper_angle or intervals"),
        ({"upper_angle": 1}, "needs parameter 'lower_angle' \\(or intervals\\)"),
        ({"intervals": []}, "list of \\[lower, upper\\] pairs"),
        ({"intervals": [[0, 1, 2]]}, "\\[0, 1, 2\\] is not one"),
        ({"intervals": [[0, "a"]]}, "is not one"),
        ({"intervals": [0, 1]}, "0 is not one"),
    ],
)
def test_bad_in_place_parameters_are_refused(params, message):
    with pytest.raises(ScanbatchError, match=message):
        make(IN_PLACE, **params)


def test_wrap_angles_runs_through_pi():
    # 16 beams over the circle: -pi + k * pi/8
    s = scan([1.0] * 16, angle_min=-math.pi, angle_increment=math.pi / 8)
    angles = np.add.accumulate([f32(-math.pi)] + [f32(math.pi / 8)] * 15)
    out = make(IN_PLACE, lower_angle=2.5, upper_angle=-2.5, wrap_angles=True).update(batch_of([s]), FilterContext())
    removed = out.ranges[0] == np.float32(11)
    assert removed.tolist() == ((angles > 2.5) | (angles < -2.5)).tolist()
    assert removed.sum() == 3  # -pi, -2.75 and 2.75
    # the same band written past pi
    past = make(IN_PLACE, lower_angle=2.5, upper_angle=2 * math.pi - 2.5, wrap_angles=True)
    assert bits(past.update(batch_of([s]), FilterContext()).ranges) == bits(out.ranges)
    # without wrap_angles the reversed band is empty, as in laser_filters
    plain = make(IN_PLACE, lower_angle=2.5, upper_angle=-2.5).update(batch_of([s]), FilterContext())
    assert not (plain.ranges[0] == np.float32(11)).any()


def test_wrap_angles_keeps_the_cpp_result_for_a_plain_band():
    rng = np.random.default_rng(5)
    for _ in range(40):
        s = scan(rng.uniform(0, 5, 50), angle_min=-3.1, angle_increment=0.12)  # up to 2.78
        lower, upper = sorted(rng.uniform(-3, 3, 2))
        want = in_place(s, float(lower), float(upper))
        got = make(IN_PLACE, lower_angle=float(lower), upper_angle=float(upper), wrap_angles=True)
        assert_same(got.update(batch_of([s]), FilterContext()), 0, want)


def test_wrap_angles_full_circle_and_intervals():
    s = scan([1, 2, 3, 4], angle_min=-3.0, angle_increment=2.0)  # -3 -1 1 3
    full = make(IN_PLACE, lower_angle=-4, upper_angle=4, wrap_angles=True).update(batch_of([s]), FilterContext())
    assert full.ranges.tolist() == [[11, 11, 11, 11]]
    both = make(IN_PLACE, intervals=[[2.5, -2.5], [-1.5, -0.5]], wrap_angles=True)
    assert both.update(batch_of([s]), FilterContext()).ranges.tolist() == [[11, 11, 3, 11]]


# --- the parity vectors, bit for bit (test_parity.py compares through the CLI within 1e-6) ----------------------


PARITY_CASES = [
    "angbounds_exact_boundary",
    "angbounds_negative_increment",
    "angbounds_nothing_selected",
    "angbounds_negative_increment_outside",
    "angbounds_inplace_negative_increment",
    "angbounds_inplace_outside",
    "angbounds_inplace_reversed_bounds",
]


@pytest.mark.parametrize("name", PARITY_CASES)
def test_parity_vectors_bit_for_bit(name):
    check_parity_bits(json.loads((PARITY / f"{name}.json").read_text()))


# --- through the CLI ---------------------------------------------------------------------------------------------

ROS2_CHAIN = """scan_to_scan_filter_chain:
  ros__parameters:
    filter1:
      name: ab
      type: laser_filters/LaserScanAngularBoundsFilter
      params: {lower_angle: -0.8, upper_angle: 0.8}
    filter2:
      name: abi
      type: laser_filters/LaserScanAngularBoundsFilterInPlace
      params: {lower_angle: 0.6, upper_angle: 0.9, replace_with_nan: true}
"""


def _filter_via_cli(tmp_path, run_cli, scans, chain_text, *options):
    from recordings import Scan, decode_scan, read_back, write_recording

    recorded = [
        Scan(s["ranges"], s["intensities"], angle_min=s["angle_min"], angle_increment=s["angle_increment"],
             time_increment=s["time_increment"], sec=s["sec"], nsec=s["nsec"])
        for s in scans
    ]  # fmt: skip
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", recorded)
    chain = tmp_path / "chain.yaml"
    chain.write_text(chain_text)
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain, "--quiet", *options)
    if result.exit_code:
        return result, []
    return result, [decode_scan(m.data, "cdr") for m in read_back(output) if m.topic == "/scan_filtered"]


def test_ros2_chain_through_the_cli(tmp_path, run_cli):
    ccw = scan([1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6], angle_min=-1.25, angle_increment=0.5, time_increment=1e-4)
    cw = scan([1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6], angle_min=3.0, angle_increment=-0.5, sec=101)
    result, got = _filter_via_cli(tmp_path, run_cli, [ccw, cw], ROS2_CHAIN)
    assert result.exit_code == 0, result.output
    first, second = got
    # ccw: -0.75 .. 0.75 kept; 0.75 is then blanked with NaN; the stamp moved by one truncated 1e-4f
    assert bits(first.ranges) == bits([2, 3, 4, math.nan]) and first.intensities.tolist() == [2, 3, 4, 0]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (100, 99_999)
    # cw in ROS 2: the first beam only (no clockwise branch)
    assert second.ranges.tolist() == [1] and np.float32(second.angle_max) == np.float32(3.0)
    result, got = _filter_via_cli(tmp_path, run_cli, [ccw], ROS2_CHAIN, "--compat", "ros1")
    assert result.exit_code == 2 and "replace_with_nan" in result.stderr and "ROS 2" in result.stderr


def test_in_place_extensions_through_the_cli(tmp_path, run_cli):
    chain = """scan_filter_chain:
- name: rear
  type: laser_filters/LaserScanAngularBoundsFilterInPlace
  params:
    intervals: [[2.5, -2.5], [-0.3, 0.3]]
    wrap_angles: true
    replacement_value: .inf
"""
    s = scan([1.0] * 12, [5.0] * 12, angle_min=-math.pi, angle_increment=math.pi / 6)
    result, got = _filter_via_cli(tmp_path, run_cli, [s], chain)
    assert result.exit_code == 0, result.output
    assert np.isinf(got[0].ranges).tolist() == [True, True] + [False] * 4 + [True] + [False] * 4 + [True]
    assert (np.asarray(got[0].intensities) == 0).sum() == 4


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ("{lower_angle: 0.5}", "filter 'abi' (laser_filters/LaserScanAngularBoundsFilterInPlace) needs parameter"),
        ("{intervals: [[0, 1]], upper_angle: 1}", "either lower_angle and upper_angle or intervals"),
        ("{intervals: [[0, x]]}", "parameter 'intervals' must be a list of"),
        ("{lower_angle: 0, upper_angle: 1, wrap_angles: 1}", "'wrap_angles' must be true or false"),
    ],
)
def test_configure_errors_through_the_cli(tmp_path, run_cli, params, message):
    chain = f"scan_filter_chain:\n- name: abi\n  type: {IN_PLACE}\n  params: {params}\n"
    result, _ = _filter_via_cli(tmp_path, run_cli, [scan([1.0, 2.0])], chain)
    assert result.exit_code == 2
    assert message in result.stderr and result.stderr.strip().count("\n") == 0
    assert "chain.yaml:" in result.stderr
