"""LaserScanFootprintFilter vs a beam-by-beam transcription of the C++ (legacy projection, square test)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import run_cli_chain
from recordings import Scan
from tf_reference import f32, project_scan
from tf_scans import beams_at_zero, buffers, build, make_batch, random_scan, scan_row

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.tf.buffer import TransformBuffer
from scanbatch.tf.messages import TransformRecord

ROS1 = "scan_filter_chain:\n- name: fp\n  type: laser_filters/LaserScanFootprintFilter\n  params: {{{params}}}\n"
ROS2 = (
    "node:\n  ros__parameters:\n    filter1:\n      name: fp\n      type: laser_filters/LaserScanFootprintFilter\n"
    "      params: {{{params}}}\n"
)


def reference(row, ref, radius, legacy):
    points = project_scan(row, "base_link", ref, legacy=legacy)
    if not points:  # a failed lookup, or no projected point: the index-channel check returns false
        return None
    out = list(row["ranges"])
    for i, (x, y, _) in points.items():
        if not (x < -radius or x > radius or y < -radius or y > radius):
            out[i] = math.nan
    return out


@pytest.mark.parametrize("layout", [ROS1, ROS2])
def test_matches_the_cpp_loop(layout):
    rng = np.random.default_rng(11)
    buf, ref = buffers(moving=True)
    # base_link -> laser is static; make the laser itself move in base_link to exercise the interpolation
    for k in range(10):
        xyz, q = (0.1 * k, 0.0, 0.3), (0.0, 0.0, math.sin(0.05 * k), math.cos(0.05 * k))
        buf.set_transform(TransformRecord("base_link", "spinner", 100 * 10**9 + k * 10**8, xyz, q), static=False)
        ref.add("base_link", "spinner", 100 * 10**9 + k * 10**8, xyz, q)
    rows = [random_scan(rng, 240, nsec=k * 10**8, time_increment=1 / 40 / 240) for k in range(4)]
    rows += [random_scan(rng, 240, nsec=k * 10**8, frame="spinner", time_increment=1 / 40 / 240) for k in range(4)]
    for row in rows:
        row["ranges"] = [r * 0.1 if math.isfinite(r) else r for r in row["ranges"]]  # mostly inside 0.5 m
        row["range_min"] = 0.0
    rows.append(random_scan(rng, 240, sec=200, frame="spinner"))  # no transform then
    batch = make_batch(rows)
    filt = build(layout.format(params="inscribed_radius: 0.5"))
    out = filt.update(batch, FilterContext(tf=buf))
    for i in range(len(batch)):
        want = reference(scan_row(batch, i), ref, 0.5, legacy=filt.flavour == "ros1")
        assert out.ok[i] == (want is not None)
        if want is not None:
            np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))
    assert out.ok.sum() == 8
    assert np.isnan(out.ranges[out.ok]).sum() > np.isnan(batch.ranges[out.ok]).sum()


def test_the_square_is_inclusive():
    buf = TransformBuffer()
    buf.set_transform(TransformRecord("base_link", "laser", 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), static=True)
    row = beams_at_zero([0.5, f32(0.50000006), 0.25])
    out = build(ROS1.format(params="inscribed_radius: 0.5")).update(make_batch([row]), FilterContext(tf=buf))
    assert np.isnan(out.ranges[0]).tolist() == [True, False, True]


def test_a_scan_without_projected_beams_fails_like_the_cpp():
    buf, _ = buffers(moving=False)
    row = random_scan(np.random.default_rng(0), 10)
    row["ranges"] = [math.nan, math.inf, 20.0, 0.0] * 2 + [math.nan, math.nan]
    batch = make_batch([row, random_scan(np.random.default_rng(1), 10)])
    out = build(ROS1.format(params="inscribed_radius: 0.5")).update(batch, FilterContext(tf=buf))
    assert out.ok.tolist() == [False, True]


def test_missing_transform_and_parameter():
    batch = make_batch([random_scan(np.random.default_rng(0), 10)])
    out = build(ROS1.format(params="inscribed_radius: 0.5")).update(batch, FilterContext())
    assert out.ok.tolist() == [False]
    for layout in (ROS1, ROS2):
        with pytest.raises(ScanbatchError, match="inscribed_radius"):
            build(layout.format(params=""))
    assert build(ROS1.format(params="inscribed_radius: 1")).tf_frames() == ("base_link",)


@pytest.mark.parametrize("layout", [ROS1, ROS2])
def test_a_one_beam_scan_loses_its_beam_like_the_cpp(layout):
    """The NaN point of a 1-beam scan fails every comparison of the square test, so it is inside."""
    buf, ref = buffers(moving=True)
    rows = [random_scan(np.random.default_rng(k), 1, nsec=k * 20_000_000, time_increment=0.001) for k in range(4)]
    for row, r in zip(rows, [3.0, math.nan, 0.0, 10.0]):  # 3 m is far outside the 1 cm square
        row["ranges"] = [r]
    batch = make_batch(rows)
    filt = build(layout.format(params="inscribed_radius: 0.01"))
    out = filt.update(batch, FilterContext(tf=buf))
    assert out.ok.tolist() == [True, False, False, False]  # no projectable beam: fails, as in the C++
    assert np.isnan(out.ranges[0, 0])
    want = reference(scan_row(batch, 0), ref, 0.01, legacy=filt.flavour == "ros1")  # the oracle divides by 0 as C++
    np.testing.assert_array_equal(out.ranges[0], np.array(want, np.float32))


@pytest.mark.parametrize("layout", [ROS1, ROS2])
def test_a_scan_stamped_zero_asks_for_the_latest_transforms(layout):
    buf, ref = buffers(moving=True)
    for k in range(10):  # a laser moving in base_link
        xyz, q = (0.1 * k, 0.0, 0.3), (0.0, 0.0, math.sin(0.05 * k), math.cos(0.05 * k))
        buf.set_transform(TransformRecord("base_link", "spinner", 100 * 10**9 + k * 10**8, xyz, q), static=False)
        ref.add("base_link", "spinner", 100 * 10**9 + k * 10**8, xyz, q)
    rng = np.random.default_rng(14)
    rows = [random_scan(rng, 60, sec=0, frame=f, time_increment=t) for f in ("laser", "spinner") for t in (0.0, 1e-3)]
    for row in rows:
        row["ranges"] = [r * 0.1 if math.isfinite(r) else r for r in row["ranges"]]
        row["range_min"] = 0.0
    batch = make_batch(rows)
    filt = build(layout.format(params="inscribed_radius: 0.5"))
    out = filt.update(batch, FilterContext(tf=buf))
    assert out.ok.tolist() == [True, True, True, False]  # the last ends 59 ms after the epoch, on a dynamic path
    for i in range(3):
        want = reference(scan_row(batch, i), ref, 0.5, legacy=filt.flavour == "ros1")
        np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))


@pytest.mark.parametrize("layout", [ROS1, ROS2])
def test_cli_one_beam_scans_lose_their_beam(layout, run_cli, tmp_path):
    scans = [Scan([r], angle_min=0.0, angle_max=0.0, angle_increment=0.0, frame_id="base_link") for r in (3.0, 20.0)]
    result, out = run_cli_chain(run_cli, tmp_path, layout.format(params="inscribed_radius: 0.01"), scans)
    assert result.exit_code == 0, result.output
    assert len(out) == 1 and math.isnan(out[0].ranges[0])  # 20 m is past range_max: no projected beam, no output
