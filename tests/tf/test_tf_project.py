"""Scan projection vs a beam-by-beam transcription of laser_geometry's transformLaserScanToPointCloud."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tf_reference import NS, f32, project_scan
from tf_scans import buffers, make_batch, random_scan, scan_row

from scanbatch.tf.messages import TransformRecord
from scanbatch.tf.project import offset_ns, project, projectable, scan_end_ns, wait_ns


def check_against_reference(batch, target, buf, ref, legacy=False):
    got = project(batch, target, buf, "ros1", legacy=legacy)
    for i in range(len(batch)):
        want = project_scan(scan_row(batch, i), target, ref, legacy=legacy)
        assert got.ok[i] == (want is not None)
        if want is None:
            continue
        assert sorted(np.flatnonzero(got.valid[i]).tolist()) == sorted(want)
        for beam, point in want.items():
            have = (got.x[i, beam], got.y[i, beam], got.z[i, beam])
            # float32 results of double maths: equal, or one float32 step apart where rounding differs
            assert np.allclose(have, point, rtol=2e-7, atol=1e-7, equal_nan=True), (i, beam, have, point)
    return got


@pytest.mark.parametrize("legacy", [False, True])
@pytest.mark.parametrize("target", ["laser", "base_link", "odom"])
def test_static_and_moving_projection_match_laser_geometry(target, legacy):
    rng = np.random.default_rng(1)
    buf, ref = buffers(moving=True)
    rows = [random_scan(rng, 180, sec=100, nsec=k * 25_000_000, time_increment=1.0 / 40 / 180) for k in range(8)]
    got = check_against_reference(make_batch(rows), target, buf, ref, legacy)
    assert got.ok.all()


def test_projection_is_exact_for_static_transforms():
    rng = np.random.default_rng(2)
    buf, ref = buffers(moving=False)
    rows = [random_scan(rng, 360, nsec=k * 1000) for k in range(4)]
    batch = make_batch(rows)
    got = project(batch, "base_link", buf, "ros1")
    for i in range(len(batch)):
        want = project_scan(scan_row(batch, i), "base_link", ref)
        mismatches = sum((got.x[i, b], got.y[i, b], got.z[i, b]) != p for b, p in want.items())
        assert mismatches <= len(want) // 100  # double rounding order differs from tf's only rarely


def test_clockwise_one_beam_and_empty_scans():
    rng = np.random.default_rng(3)
    buf, ref = buffers(moving=True)
    check_against_reference(make_batch([random_scan(rng, 90, clockwise=True) for _ in range(3)]), "odom", buf, ref)
    one = random_scan(rng, 1, time_increment=0.01)
    one["ranges"] = [3.0]
    got = check_against_reference(make_batch([one]), "odom", buf, ref)
    assert got.valid.tolist() == [[True]] and np.isnan(got.x).all()  # laser_geometry's ratio 0 * inf is NaN
    empty = make_batch([random_scan(rng, 0)])
    got = project(empty, "odom", buf, "ros1")
    assert got.ok.tolist() == [True] and got.x.shape == (1, 0)


def test_missing_transforms_fail_their_scans():
    rng = np.random.default_rng(4)
    buf, _ = buffers(moving=True)
    rows = [
        random_scan(rng, 50, sec=100),
        random_scan(rng, 50, sec=200),  # after the odom samples
        random_scan(rng, 50, sec=100, frame="other"),  # not in the tree
        random_scan(rng, 50, sec=100, nsec=579_000_000, time_increment=0.0001),  # its end is past the last sample
    ]
    got = project(make_batch(rows), "odom", buf, "ros1")
    assert got.ok.tolist() == [True, False, False, False]
    assert sum(got.errors.values()) == 3
    assert any("not connected" in e or "does not exist" in e for e in got.errors)
    with_wait = project(make_batch(rows[:1]), "odom", buf, "ros1", wait=True)
    assert with_wait.ok.all()


def test_validity_follows_laser_geometry():
    row = {
        "ranges": [0.1, 0.0999999, 10.0, 9.999999, math.nan, math.inf, -1.0, 5.0],
        "angle_min": 0.0,
        "angle_increment": 0.1,
        "time_increment": 0.0,
        "range_min": f32(0.1),
        "range_max": 10.0,
        "sec": 1,
        "nsec": 0,
        "frame_id": "laser",
    }
    assert projectable(make_batch([row])).tolist() == [[True, False, False, True, False, False, False, True]]


def test_lookup_times():
    ti = np.array([np.float32(1.0 / 40 / 720)], np.float32)
    # ROS1: size_t * float in float, ros::Duration::fromSec rounding to the nearest ns
    want = math.floor(float(np.float32(np.float32(719) * ti[0])) * 1e9 + 0.5)
    assert offset_ns(719, ti, in_float=True, rounded=True)[0] == want
    # ROS 2: double product, truncated
    assert offset_ns(719, ti, in_float=False, rounded=False)[0] == int(719 * float(ti[0]) * 1e9)
    batch = make_batch(
        [random_scan(np.random.default_rng(0), 720, sec=5, nsec=999_999_999, time_increment=float(ti[0]))]
    )
    assert scan_end_ns(batch, "ros1")[0] == 5 * NS + 999_999_999 + want
    assert wait_ns(batch, "ros1")[0] > scan_end_ns(batch, "ros1")[0]
    assert offset_ns(3, np.array([-0.5], np.float32), True, True)[0] == -1_500_000_000


@pytest.mark.parametrize("legacy", [False, True])
@pytest.mark.parametrize("target", ["laser", "base_link", "odom"])
def test_a_one_beam_scan_projects_to_nan_like_laser_geometry(target, legacy):
    rng = np.random.default_rng(5)
    buf, ref = buffers(moving=True)
    rows = [random_scan(rng, 1, nsec=k * 20_000_000, time_increment=0.001) for k in range(4)]
    for row, r in zip(rows, [3.0, math.nan, 0.0, 10.0]):  # projectable, NaN, below range_min, at range_max
        row["ranges"] = [r]
    got = check_against_reference(make_batch(rows), target, buf, ref, legacy)  # the oracle divides by 0 as C++
    assert got.ok.all() and got.valid.tolist() == [[True], [False], [False], [False]]
    assert np.isnan(got.x[0, 0]) and np.isnan(got.y[0, 0]) and np.isnan(got.z[0, 0])
    assert project(make_batch(rows), target, buf, "ros2", legacy=legacy, need_z=False).z is None


def test_a_scan_stamped_zero_asks_for_the_latest():
    rng = np.random.default_rng(6)
    buf, ref = buffers(moving=True)
    still = random_scan(rng, 90, sec=0, nsec=0, time_increment=0.0)
    timed = random_scan(rng, 90, sec=0, nsec=0, time_increment=0.001)  # its end is 89 ms after the epoch
    one = random_scan(rng, 1, sec=0, nsec=0, time_increment=0.001)  # end = stamp + 0 * dt: the latest too
    for target, oks in [("odom", [True, False, True]), ("base_link", [True, True, True])]:
        got = check_against_reference(make_batch([still, timed]), target, buf, ref)
        got_one = check_against_reference(make_batch([one]), target, buf, ref)
        assert got.ok.tolist() + got_one.ok.tolist() == oks, target
    newest = 100 * NS + 29 * 20_000_000  # odom -> base_link's newest sample
    batch = make_batch([still])
    row = dict(still, sec=newest // NS, nsec=newest % NS)
    at_newest = project(make_batch([row]), "odom", buf, "ros1")
    latest = project(batch, "odom", buf, "ros1")
    assert np.array_equal(latest.x, at_newest.x, equal_nan=True) and np.array_equal(
        latest.y, at_newest.y, equal_nan=True
    )
    # as_of: the buffer as it was after its first odom sample (version 2): the oldest sample, at 99.9 s
    early = project(batch, "odom", buf, "ros1", as_of=np.array([2]))
    row = dict(still, sec=99, nsec=900_000_000)
    assert np.array_equal(early.x, project(make_batch([row]), "odom", buf, "ros1").x, equal_nan=True)


def test_interleaved_frames_are_looked_up_per_frame():
    rng = np.random.default_rng(7)
    buf, ref = buffers(moving=True)
    for parent, child in (("base_link", "rear"), ("odom", "beacon")):
        xyz, q = (-0.3, 0.1, 0.2), (0.0, 0.0, 1.0, 0.0)
        buf.set_transform(TransformRecord(parent, child, 0, xyz, q), static=True)
        ref.add(parent, child, 0, xyz, q, static=True)
    frames = ["laser", "rear", "laser", "beacon", "nowhere", "rear", "laser"]
    rows = [random_scan(rng, 40, nsec=k * 20_000_000, frame=f, time_increment=1e-4) for k, f in enumerate(frames)]
    got = check_against_reference(make_batch(rows), "odom", buf, ref)
    assert got.ok.tolist() == [f != "nowhere" for f in frames]
