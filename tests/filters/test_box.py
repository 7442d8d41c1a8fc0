"""LaserScanBoxFilter vs a beam-by-beam transcription of the C++ (laser_geometry projection + inBox)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import run_cli_chain
from recordings import Scan
from tf_reference import f32, project_scan, wait_ok
from tf_scans import beams_at_zero, buffers, build, make_batch, moving_rows, random_scan, scan_row

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.tf.buffer import TransformBuffer

BOX = {"min_x": -0.5, "max_x": 2.0, "min_y": -1.5, "max_y": 1.0, "min_z": -0.5, "max_z": 1.0}


def box_chain(frame="odom", invert=False, **limits):
    params = {**BOX, **limits, "box_frame": frame, "invert": invert}
    text = ", ".join(f"{k}: {str(v).lower() if isinstance(v, bool) else v}" for k, v in params.items())
    return f"scan_filter_chain:\n- name: box\n  type: laser_filters/LaserScanBoxFilter\n  params: {{{text}}}\n"


def reference(row: dict, frame: str, ref, invert: bool, limits: dict) -> list[float] | None:
    """The C++ update(): None when it returns false."""
    if not wait_ok(row, frame, ref):
        return None
    points = project_scan(row, frame, ref)
    if points is None:
        return None
    out = list(row["ranges"])
    for i, (x, y, z) in points.items():
        inside = (
            limits["min_x"] < x < limits["max_x"]
            and limits["min_y"] < y < limits["max_y"]
            and limits["min_z"] < z < limits["max_z"]
        )
        if inside != invert:
            out[i] = math.nan
    return out


def check(batch, filt, buf, ref, invert, limits, frame):
    out = filt.update(batch, FilterContext(tf=buf))
    for i in range(len(batch)):
        want = reference(scan_row(batch, i), frame, ref, invert, limits)
        assert out.ok[i] == (want is not None)
        if want is not None:
            np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))
    return out


@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("frame", ["laser", "base_link", "odom"])
def test_matches_the_cpp_loop(frame, invert):
    rng = np.random.default_rng(7)
    buf, ref = buffers(moving=True)
    batch = make_batch(moving_rows(rng))  # the last scan is past the odom samples: fails in odom only
    out = check(batch, build(box_chain(frame, invert)), buf, ref, invert, BOX, frame)
    assert out.ok.sum() == (6 if frame == "odom" else 7)
    assert np.isnan(out.ranges).sum() > np.isnan(batch.ranges).sum()


def test_limits_are_strict_and_double():
    # identity transform: beam 0 at angle 0 has x == r exactly, y == 0, z == 0
    row = beams_at_zero([1.0, f32(1.0000001), 0.5])
    batch = make_batch([row])
    ctx = FilterContext(tf=TransformBuffer())

    def run(**limits):
        out = build(box_chain("laser", **limits)).update(batch, ctx)
        return np.isnan(out.ranges[0]).tolist()

    assert run(min_x=0.0, max_x=1.0, min_z=-1.0) == [False, False, True]  # x == max_x is outside
    assert run(min_x=0.0, max_x=1.0 + 1e-12, min_z=-1.0) == [True, False, True]  # a double just above 1.0
    assert run(min_x=1.0, max_x=5.0, min_z=-1.0) == [False, True, False]
    assert run(min_x=0.9999999999, max_x=5.0, min_z=-1.0) == [True, True, False]
    assert run(min_x=0.0, max_x=5.0, min_z=0.0) == [False, False, False]  # z == 0 is not > min_z 0


def test_unprojected_beams_are_never_touched():
    row = {
        "ranges": [math.nan, math.inf, -math.inf, 10.0, 0.01, 1.0, 11.0],
        "angle_min": 0.0,
        "angle_increment": 0.01,
        "time_increment": 0.0,
        "range_min": 0.05,
        "range_max": 10.0,
        "sec": 1,
        "nsec": 0,
        "frame_id": "laser",
    }
    batch = make_batch([row])
    ctx = FilterContext()  # no buffer at all: the box is in the laser frame
    for invert, removed in ((False, [5]), (True, [])):
        out = build(box_chain("laser", invert, min_x=0.5, max_x=1.5, min_z=-1.0)).update(batch, ctx)
        nan = np.flatnonzero(np.isnan(out.ranges[0])).tolist()
        assert nan == sorted([0, *removed])
    out = build(box_chain("laser", True, min_x=5.0, max_x=6.0, min_z=-1.0)).update(batch, ctx)
    assert np.flatnonzero(np.isnan(out.ranges[0])).tolist() == [0, 5]  # only the projected beam 5 is outside


def test_a_missing_transform_fails_the_scan():
    rng = np.random.default_rng(0)
    batch = make_batch([random_scan(rng, 20)])
    out = build(box_chain("map")).update(batch, FilterContext(tf=TransformBuffer()))
    assert out.ok.tolist() == [False]


def test_projection_failure_after_the_wait_fails_too():
    """The C++ returns true unfiltered here (up_and_running_); scanbatch drops the scan."""
    buf, _ = buffers(moving=True)  # odom samples from 99.9 s to 100.58 s
    rng = np.random.default_rng(0)
    row = random_scan(rng, 100, sec=100, nsec=0, time_increment=0.0)
    row["sec"], row["nsec"] = 99, 800_000_000  # start before the first sample ...
    row["time_increment"] = f32(0.2 / 100)  # ... end after it: waitForTransform at the end succeeds
    out = build(box_chain("odom")).update(make_batch([row]), FilterContext(tf=buf))
    assert out.ok.tolist() == [False]
    assert any("no transform odom -> base_link" in k for k in buf.failures)


def test_defaults_ros1_and_required_ros2():
    filt = build("scan_filter_chain:\n- name: b\n  type: laser_filters/LaserScanBoxFilter\n  params: {}\n")
    p = filt.params
    assert (p.box_frame, p.min_x, p.max_x, p.min_y, p.max_y, p.min_z, p.max_z, p.invert) == (
        "base_link",
        -1.0,
        1.0,
        -1.0,
        1.0,
        -1.0,
        1.0,
        False,
    )
    assert filt.tf_frames() == ("base_link",)
    ros2 = "node:\n  ros__parameters:\n    filter1:\n      name: b\n      type: laser_filters/LaserScanBoxFilter\n"
    with pytest.raises(ScanbatchError, match="needs parameter 'box_frame'"):
        build(ros2 + "      params: {}\n")
    with pytest.raises(ScanbatchError, match="needs parameter 'max_z'"):
        build(ros2 + "      params: {box_frame: a, min_x: 0.0, max_x: 1.0, min_y: 0.0, max_y: 1.0, min_z: 0.0}\n")


ONE_BEAM = [0.5, math.nan, 0.0, 10.0]  # projectable, NaN, below range_min, at range_max
HUGE = {"min_x": -50.0, "max_x": 50.0, "min_y": -50.0, "max_y": 50.0, "min_z": -50.0, "max_z": 50.0}


@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("frame", ["laser", "odom"])
def test_a_one_beam_scan_is_never_inside_like_the_cpp(frame, invert):
    """laser_geometry projects the only beam to NaN: kept without invert, removed with it (when projectable)."""
    rng = np.random.default_rng(9)
    buf, ref = buffers(moving=True)
    rows = [random_scan(rng, 1, nsec=k * 20_000_000, time_increment=0.001) for k in range(len(ONE_BEAM))]
    for row, r in zip(rows, ONE_BEAM):
        row["ranges"] = [r]
    out = check(make_batch(rows), build(box_chain(frame, invert, **HUGE)), buf, ref, invert, HUGE, frame)
    assert out.ok.all()
    assert np.isnan(out.ranges[:, 0]).tolist() == [invert, True, False, False]  # 0.5 m would be inside otherwise


def test_a_scan_stamped_zero_is_filtered_with_the_latest_transforms():
    rng = np.random.default_rng(10)
    buf, ref = buffers(moving=True)
    still = random_scan(rng, 240, sec=0, nsec=0, time_increment=0.0)
    timed = random_scan(rng, 240, sec=0, nsec=0, time_increment=0.0001)  # waits for 24 ms after the epoch
    batch = make_batch([still, timed])
    out = check(batch, build(box_chain("odom")), buf, ref, False, BOX, "odom")
    assert out.ok.tolist() == [True, False]
    newest = 100 * 10**9 + 29 * 20_000_000  # the newest odom -> base_link sample
    at_newest = build(box_chain("odom")).update(
        make_batch([dict(still, sec=newest // 10**9, nsec=newest % 10**9)]), FilterContext(tf=buf)
    )
    np.testing.assert_array_equal(out.ranges[0], at_newest.ranges[0])
    assert check(batch, build(box_chain("base_link")), buf, ref, False, BOX, "base_link").ok.all()  # static path


def test_cli_one_beam_scans(run_cli, tmp_path):
    scans = [Scan([r], angle_min=0.0, angle_max=0.0, angle_increment=0.0) for r in (0.5, math.nan, 20.0)]
    for invert, want in ((False, [0.5, math.nan, 20.0]), (True, [math.nan, math.nan, 20.0])):
        (tmp_path / str(invert)).mkdir()
        result, out = run_cli_chain(run_cli, tmp_path / str(invert), box_chain("laser", invert, **HUGE), scans)
        assert result.exit_code == 0, result.output
        np.testing.assert_array_equal([m.ranges[0] for m in out], np.array(want, np.float32))
