"""TransformBuffer: tf2 semantics (static, interpolated, chained, failing lookups) against a plain-Python tf2."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from tf_reference import RefBuffer, rotate

from scanbatch.tf.buffer import TransformBuffer, static_transform
from scanbatch.tf.messages import TransformRecord

S = 1_000_000_000


def yaw(a: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))


def rec(parent, child, t_ns, xyz=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0)):
    return TransformRecord(parent, child, t_ns, tuple(xyz), tuple(q))


def apply(found, k, point):
    return found.rotation[k].apply(point) + found.translation[k]


def test_static_holds_at_every_time():
    buf = TransformBuffer()
    buf.set_transform(rec("base_link", "laser", 5 * S, (0.2, -0.1, 0.3), yaw(0.5)), static=True)
    found = buf.lookup("base_link", "laser", np.array([0, 5 * S, 10**18]))
    assert found.ok.all() and found.error is None
    expected = np.array(rotate(yaw(0.5), (1.0, 0.0, 0.0))) + np.array([0.2, -0.1, 0.3])
    for k in range(3):
        assert np.allclose(apply(found, k, [1.0, 0.0, 0.0]), expected, atol=1e-15)
    back = buf.lookup("laser", "base_link", np.array([7]))
    assert np.allclose(back.rotation[0].apply(expected) + back.translation[0], [1.0, 0.0, 0.0], atol=1e-15)


def test_dynamic_is_interpolated_and_exact_at_samples():
    buf = TransformBuffer()
    buf.set_transform(rec("odom", "base_link", 10 * S, (0.0, 0.0, 0.0), yaw(0.0)), static=False)
    buf.set_transform(rec("odom", "base_link", 12 * S, (2.0, 4.0, 0.0), yaw(1.0)), static=False)
    times = np.array([10 * S, 11 * S, 11 * S + S // 2, 12 * S])
    found = buf.lookup("odom", "base_link", times)
    assert found.ok.all()
    assert np.allclose(found.translation, [[0, 0, 0], [1, 2, 0], [1.5, 3, 0], [2, 4, 0]], atol=1e-15)
    assert np.allclose(found.rotation.as_euler("xyz")[:, 2], [0.0, 0.5, 0.75, 1.0], atol=1e-15)
    assert found.translation[3].tolist() == [2.0, 4.0, 0.0]  # the sample itself, not an interpolation
    assert found.rotation[3].as_quat().tolist() == pytest.approx(list(yaw(1.0)), abs=0)


def test_outside_the_samples_fails_for_those_times_only():
    buf = TransformBuffer()
    buf.set_transform(rec("odom", "base_link", 10 * S), static=False)
    buf.set_transform(rec("odom", "base_link", 12 * S, (1.0, 0, 0)), static=False)
    found = buf.lookup("odom", "base_link", np.array([9 * S, 10 * S, 11 * S, 12 * S + 1]))
    assert found.ok.tolist() == [False, True, True, False]
    assert found.error == "no transform odom -> base_link at the scan's time (before its oldest sample)"
    assert found.translation[0].tolist() == [0.0, 0.0, 0.0]  # failed entries hold the identity


def test_a_single_dynamic_sample_answers_its_stamp_only():
    buf = TransformBuffer()
    buf.set_transform(rec("odom", "base_link", 10 * S, (1.0, 0, 0)), static=False)
    assert buf.lookup("odom", "base_link", np.array([10 * S, 10 * S + 1])).ok.tolist() == [True, False]


def test_chains_through_the_tree():
    buf = TransformBuffer()
    ref = RefBuffer()
    edges = [
        ("map", "odom", True, (1.0, 2.0, 0.0), yaw(0.3)),
        ("odom", "base_link", False, None, None),
        ("base_link", "laser", True, (0.2, 0.0, 0.3), (0.0, 0.0, 1.0, 0.0)),
        ("base_link", "camera", True, (0.1, 0.05, 0.5), (0.5, -0.5, 0.5, -0.5)),
    ]
    for parent, child, static, xyz, q in edges:
        if static:
            buf.set_transform(rec(parent, child, 0, xyz, q), static=True)
            ref.add(parent, child, 0, xyz, q, static=True)
    for k in range(6):
        xyz, q = (0.5 * k, -0.2 * k, 0.0), yaw(0.4 * k)
        buf.set_transform(rec("odom", "base_link", (100 + k) * S, xyz, q), static=False)
        ref.add("odom", "base_link", (100 + k) * S, xyz, q)
    times = np.array([100 * S, 101 * S + 123_456_789, 104 * S + S // 3, 105 * S])
    for target, source in [("map", "laser"), ("laser", "map"), ("camera", "laser"), ("odom", "camera")]:
        found = buf.lookup(target, source, times)
        assert found.ok.all(), found.error
        for k, t in enumerate(times):
            tr, q = ref.lookup(target, source, int(t))
            for point in ([1.0, 0.0, 0.0], [0.3, -2.0, 0.7]):
                want = np.array(rotate(q, point)) + tr
                assert np.allclose(apply(found, k, point), want, atol=1e-12), (target, source, k)


def test_random_trees_match_the_reference():
    rng = random.Random(4)
    for _ in range(20):
        buf, ref = TransformBuffer(), RefBuffer()
        frames = ["f0"]
        for i in range(1, 6):
            parent, child = rng.choice(frames), f"f{i}"
            frames.append(child)
            static = rng.random() < 0.5
            for k in range(1 if static else 4):
                q = tuple(rng.gauss(0, 1) for _ in range(4))
                n = math.sqrt(sum(v * v for v in q))
                q = tuple(v / n for v in q)
                xyz = tuple(rng.uniform(-3, 3) for _ in range(3))
                buf.set_transform(rec(parent, child, (k * 7 + 10) * S // 10, xyz, q), static=static)
                ref.add(parent, child, (k * 7 + 10) * S // 10, xyz, q, static=static)
        times = np.array([rng.randrange(0, 4 * S) for _ in range(12)] + [0])  # 0: tf2's "latest"
        target, source = rng.sample(frames, 2)
        found = buf.lookup(target, source, times)
        for k, t in enumerate(times):
            want = ref.lookup(target, source, int(t))
            assert found.ok[k] == (want is not None)
            if want is not None:
                point = [0.7, -1.1, 0.4]
                assert np.allclose(apply(found, k, point), np.array(rotate(want[1], point)) + want[0], atol=1e-9)


def test_unconnected_unknown_same_and_empty_frames():
    buf = TransformBuffer()
    buf.set_transform(rec("base_link", "laser", 0), static=True)
    buf.set_transform(rec("world", "marker", 0), static=True)
    t = np.array([5 * S])
    found = buf.lookup("world", "laser", t)
    assert not found.ok[0] and "not connected" in found.error
    found = buf.lookup("map", "laser", t)
    assert not found.ok[0] and '"map" does not exist' in found.error
    same = buf.lookup("nowhere", "nowhere", t)
    assert same.ok[0] and same.translation[0].tolist() == [0, 0, 0]
    assert not buf.lookup("", "laser", t).ok[0]
    assert not buf.lookup("", "", t).ok[0]


def test_leading_slashes_are_dropped():
    buf = TransformBuffer()
    buf.set_transform(rec("/base_link", "/laser", 0, (1.0, 0, 0)), static=True)
    assert buf.lookup("base_link", "/laser", np.array([0])).translation[0].tolist() == [1.0, 0.0, 0.0]
    assert buf.lookup("//base_link", "laser", np.array([0])).ok[0]


def test_refused_transforms_are_counted():
    buf = TransformBuffer()
    assert not buf.set_transform(rec("a", "a", 0), static=True)
    assert not buf.set_transform(rec("", "a", 0), static=True)
    assert not buf.set_transform(rec("a", "b", 0, (math.nan, 0, 0)), static=True)
    assert not buf.set_transform(rec("a", "b", 0, q=(0, 0, 0, 0.9)), static=True)  # |q|^2 = 0.81
    assert buf.set_transform(rec("a", "b", 0, q=(0, 0, 0, 0.999)), static=True)  # within tf2's tolerance
    assert buf.set_transform(rec("o", "c", S), static=False)
    assert not buf.set_transform(rec("o", "c", S, (1.0, 0, 0)), static=False)  # TF_REPEATED_DATA: first one kept
    assert buf.lookup("o", "c", np.array([S])).translation[0].tolist() == [0.0, 0.0, 0.0]
    assert sum(buf.rejected.values()) == 5
    assert buf.lookup("a", "b", np.array([0])).rotation[0].as_quat().tolist() == [0.0, 0.0, 0.0, 1.0]


def test_out_of_order_samples_are_sorted():
    buf = TransformBuffer()
    for t, x in [(3, 3.0), (1, 1.0), (2, 2.0)]:
        buf.set_transform(rec("o", "b", t * S, (x, 0, 0)), static=False)
    assert buf.lookup("o", "b", np.array([S + S // 2])).translation[0, 0] == pytest.approx(1.5)


def test_a_new_parent_starts_the_frame_over():
    buf = TransformBuffer()
    buf.set_transform(rec("odom", "base_link", S), static=False)
    buf.set_transform(rec("odom", "base_link", 2 * S), static=False)
    buf.set_transform(rec("map", "base_link", 3 * S), static=False)
    assert not buf.lookup("odom", "base_link", np.array([S])).ok[0]
    assert buf.lookup("map", "base_link", np.array([3 * S])).ok[0]
    assert any("moved from parent odom to map" in r for r in buf.rejected)


def test_pinned_transforms_override_the_recording():
    buf = TransformBuffer()
    buf.set_transform(static_transform("base_link", "laser", 1.0, 0, 0, 0, 0, 0), static=True, pinned=True)
    assert not buf.set_transform(rec("base_link", "laser", 0, (5.0, 0, 0)), static=True)
    assert not buf.set_transform(rec("base_link", "laser", S, (5.0, 0, 0)), static=False)
    assert buf.lookup("base_link", "laser", np.array([S])).translation[0].tolist() == [1.0, 0.0, 0.0]


def test_static_transform_uses_yaw_pitch_roll_like_static_transform_publisher():
    record = static_transform("a", "b", 1, 2, 3, math.pi / 2, 0, 0)
    assert record.translation == (1, 2, 3)
    assert np.allclose(rotate(record.rotation, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), atol=1e-15)
    record = static_transform("a", "b", 0, 0, 0, 0.3, 0.2, 0.1)  # q = Rz(yaw) Ry(pitch) Rx(roll)
    cy, sy, cp, sp, cr, sr = (f(a / 2) for a in (0.3, 0.2, 0.1) for f in (math.cos, math.sin))
    want = (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )
    assert np.allclose(record.rotation, want, atol=1e-15)


def test_prune_keeps_what_interpolation_needs():
    buf = TransformBuffer()
    for k in range(20):
        buf.set_transform(rec("o", "b", k * S, (float(k), 0, 0)), static=False)
    buf.prune(10 * S + S // 2)
    assert not buf.lookup("o", "b", np.array([9 * S])).ok[0]
    found = buf.lookup("o", "b", np.array([10 * S + S // 2, 19 * S]))
    assert found.ok.all() and found.translation[:, 0].tolist() == [10.5, 19.0]


def test_waiting():
    buf = TransformBuffer()
    assert buf.waiting("odom", "laser", 5 * S)  # nothing known yet: may still come
    assert not buf.waiting("laser", "laser", 5 * S)
    assert not buf.waiting("", "laser", 5 * S)
    buf.set_transform(rec("base_link", "laser", 0), static=True)
    assert not buf.waiting("base_link", "laser", 5 * S)
    assert buf.waiting("odom", "laser", 5 * S)
    buf.set_transform(rec("odom", "base_link", 4 * S), static=False)
    assert buf.waiting("odom", "laser", 5 * S)  # the newest odom sample is before the time
    buf.set_transform(rec("odom", "base_link", 6 * S), static=False)
    assert not buf.waiting("odom", "laser", 5 * S)
    assert not buf.waiting("odom", "laser", 1 * S)  # too old: it will never be answerable, do not wait
    assert buf.newest_ns() == 6 * S


def test_edges_above_the_common_frame_are_not_needed():
    buf = TransformBuffer()
    buf.set_transform(rec("map", "odom", 5 * S), static=False)  # known at 5 s only
    buf.set_transform(rec("odom", "base_link", 0), static=True)
    buf.set_transform(rec("base_link", "laser", 0, (0.2, 0, 0)), static=True)
    buf.set_transform(rec("base_link", "camera", 0, (0.0, 1.0, 0)), static=True)
    assert buf.lookup("camera", "laser", np.array([9 * S])).ok[0]
    assert not buf.lookup("map", "laser", np.array([9 * S])).ok[0]
    assert not buf.waiting("camera", "laser", 9 * S)


def test_time_zero_is_the_latest_common_time_of_the_path():
    buf, ref = TransformBuffer(), RefBuffer()
    samples = [
        ("map", "odom", [(2 * S, 0.0), (6 * S, 4.0)]),  # newest 6 s
        ("odom", "base_link", [(1 * S, 0.0), (3 * S, 2.0), (5 * S, 4.0)]),  # newest 5 s: the common time
        ("map", "beacon", [(9 * S, 7.0)]),  # not on the laser's path to odom
    ]
    for parent, child, points in samples:
        for t, x in points:
            buf.set_transform(rec(parent, child, t, (x, 0, 0)), static=False)
            ref.add(parent, child, t, (x, 0, 0), (0, 0, 0, 1))
    buf.set_transform(rec("base_link", "laser", 0, (0.5, 0, 0)), static=True)
    ref.add("base_link", "laser", 0, (0.5, 0, 0), (0, 0, 0, 1), static=True)
    for target, want_x in [("map", 3.0 + 4.0 + 0.5), ("odom", 4.5), ("base_link", 0.5)]:
        found = buf.lookup(target, "laser", np.array([0]))
        assert found.ok[0] and found.translation[0].tolist() == [want_x, 0.0, 0.0], target
        assert ref.lookup(target, "laser", 0)[0] == (want_x, 0.0, 0.0)
    # map -> odom is interpolated at 5 s; beacon <- map has one edge, whose newest (9 s) is the time
    assert buf.lookup("beacon", "map", np.array([0])).translation[0].tolist() == [-7.0, 0.0, 0.0]
    # beacon <- laser: the common time is 5 s, which beacon's single sample (9 s) cannot answer, as in tf2
    found = buf.lookup("beacon", "laser", np.array([0, 0]))
    assert not found.ok.any() and "beacon" in found.error and ref.lookup("beacon", "laser", 0) is None


def test_time_zero_leaves_out_zero_stamps_and_static_paths():
    buf = TransformBuffer()
    buf.set_transform(rec("base_link", "laser", 7 * S, (0.5, 0, 0)), static=True)
    found = buf.lookup("base_link", "laser", np.array([0]))  # a static path: time 0 itself, which statics answer
    assert found.ok[0] and found.translation[0, 0] == 0.5
    buf.set_transform(rec("odom", "base_link", 0, (1.0, 0, 0)), static=False)  # a dynamic sample stamped 0
    buf.set_transform(rec("map", "odom", 0, (2.0, 0, 0)), static=False)
    buf.set_transform(rec("map", "odom", 4 * S, (4.0, 0, 0)), static=False)
    # base_link's newest stamp is 0, left out: the common time is odom's 4 s, which base_link's one sample (at 0)
    # cannot answer, although both edges hold a sample at 0
    assert not buf.lookup("map", "laser", np.array([0])).ok[0]
    found = buf.lookup("odom", "laser", np.array([0]))  # only the 0-stamped edge: time 0, its sample
    assert found.ok[0] and found.translation[0, 0] == 1.5


def test_time_zero_as_of_an_earlier_buffer_version():
    buf = TransformBuffer()
    buf.set_transform(rec("base_link", "laser", 0, (0.5, 0, 0)), static=True)
    versions = []
    for k in range(1, 6):  # odom -> base_link at 1..5 s, x = k
        buf.set_transform(rec("odom", "base_link", k * S, (float(k), 0, 0)), static=False)
        versions.append(buf.version)
    buf.set_transform(rec("odom", "base_link", S // 2, (0.5, 0, 0)), static=False)  # arrives late, older stamp
    late = buf.version
    as_of = np.array([versions[0], versions[2], versions[4], late, 1])
    found = buf.lookup("odom", "laser", np.zeros(5, np.int64), as_of)
    assert found.ok.tolist() == [True, True, True, True, False]  # version 1: only the static laser edge existed
    assert found.translation[:4, 0].tolist() == [1.5, 3.5, 5.5, 5.5]
    assert "had arrived" in found.error
    assert buf.lookup("odom", "laser", np.array([0])).translation[0, 0] == 5.5  # without as_of: everything
    mixed = buf.lookup("odom", "laser", np.array([0, 2 * S]), np.array([versions[0], versions[0]]))
    assert mixed.translation[:, 0].tolist() == [1.5, 2.5]  # as_of only matters at time 0
    buf.prune(3 * S)  # versions stay with their samples
    assert buf.lookup("odom", "laser", np.array([0]), np.array([versions[3]])).translation[0, 0] == 4.5


def test_waiting_at_time_zero_ends_once_connected():
    buf = TransformBuffer()
    buf.set_transform(rec("base_link", "laser", 0), static=True)
    assert buf.waiting("odom", "laser", 0)
    buf.set_transform(rec("odom", "base_link", 4 * S), static=False)
    assert not buf.waiting("odom", "laser", 0)
