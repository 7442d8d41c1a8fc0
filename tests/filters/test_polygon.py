"""LaserScanPolygonFilter and StaticLaserScanPolygonFilter vs beam-by-beam transcriptions of the C++."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tf_reference import f32, in_polygon, project_scan, rotate, wait_ok
from tf_scans import beams_at_zero, buffers, build, make_batch, moving_rows, random_scan, scan_row

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.filters.polygon import in_polygon as vector_in_polygon
from scanbatch.filters.polygon import padded, parse_polygon
from scanbatch.tf.buffer import TransformBuffer

SQUARE = [[-0.5, -0.5], [1.5, -0.5], [1.5, 0.8], [-0.5, 0.8]]
CONCAVE = [[0.0, 0.0], [2.0, -1.0], [1.0, 0.0], [2.0, 1.0], [0.3, 0.7], [0.3, 1.9], [-1.2, 0.4]]


def chain(kind: str, polygon, frame: str, invert=False, padding=0.0) -> str:
    return (
        f"scan_filter_chain:\n- name: p\n  type: laser_filters/{kind}\n  params:\n"
        f"    polygon: {polygon!s}\n    polygon_frame: {frame}\n    invert: {str(invert).lower()}\n"
        f"    polygon_padding: {padding}\n"
    )


def vertices(polygon, padding=0.0) -> list[tuple[float, float]]:
    """The C++ polygon: Point32 floats, written with std::to_string, read back, padded."""
    out = []
    for x, y in polygon:
        x, y = (f32(float(f"{f32(v):f}")) for v in (x, y))
        sign = lambda v: (v > 0) - (v < 0)  # noqa: E731
        out.append((f32(x + sign(x) * padding), f32(y + sign(y) * padding)))
    return out


def test_parse_polygon_forms_and_rounding():
    assert parse_polygon([[0.1234567, -2], [1, 1], [0, 3]]) == (
        (f32(0.123457), -2.0),
        (1.0, 1.0),
        (0.0, 3.0),
    )
    assert parse_polygon([]) == ()
    assert parse_polygon("[[0.1234567, 1], [2,2], [3.5e-1 ,  -4]]") == (
        (f32(0.1234567), 1.0),
        (2.0, 2.0),
        (f32(0.35), -4.0),
    )
    assert parse_polygon("[]") == ()
    for bad in (
        [[0, 0], [1, 1]],
        [[0, 0]],
        [[0, 0], [1, 1], [2]],
        [[0, 0], [1, 1], [2, True]],
        [[0, 0], [1, 1], [2, "x"]],
        [[0, 0], [1, 1], [2, math.nan]],
        "[[0, 0], [1, 1]]",
        "[[0, 0], [1, 1], [2, x]]",
        "[[0, 0], [1, 1], [2, 3, 4]]",
        "0, 0, 1",
        "[[0, 0], [1, 1], [2, 3]] junk",
        3,
    ):
        with pytest.raises(ValueError):
            parse_polygon(bad)


def test_padding_moves_vertices_away_from_the_axes():
    vx, vy = padded(((1.0, -2.0), (0.0, 3.0), (-1.0, 0.0)), 0.25)
    assert vx.tolist() == [1.25, 0.0, -1.25] and vy.tolist() == [-2.25, 3.25, 0.0]


def test_crossing_test_matches_the_cpp():
    rng = np.random.default_rng(5)
    for polygon in (SQUARE, CONCAVE):
        poly = vertices(polygon)
        vx, vy = (np.array(v, np.float32) for v in zip(*poly))
        px = rng.uniform(-2, 3, 4000).astype(np.float32)
        py = rng.uniform(-2, 3, 4000).astype(np.float32)
        px[:50], py[:50] = vx[np.arange(50) % len(vx)], vy[np.arange(50) % len(vy)]  # on the vertices
        py[50:100] = vy[0]  # on a vertex's horizontal line
        got = vector_in_polygon(px.reshape(40, 100), py.reshape(40, 100), vx, vy).ravel()
        want = [in_polygon(float(x), float(y), poly) for x, y in zip(px, py)]
        assert got.tolist() == want
    assert not vector_in_polygon(px, py, np.zeros(0, np.float32), np.zeros(0, np.float32)).any()


def polygon_reference(row, frame, ref, polygon, invert):
    if not wait_ok(row, frame, ref):
        return None
    points = project_scan(row, frame, ref)
    if points is None:
        return None
    out = list(row["ranges"])
    for i, (x, y, _) in points.items():
        if in_polygon(x, y, polygon) != invert:
            out[i] = math.nan
    return out


@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("frame", ["laser", "base_link", "odom"])
def test_polygon_filter_matches_the_cpp_loop(frame, invert):
    rng = np.random.default_rng(8)
    buf, ref = buffers(moving=True)
    batch = make_batch(moving_rows(rng))
    filt = build(chain("LaserScanPolygonFilter", CONCAVE, frame, invert, padding=0.1))
    out = filt.update(batch, FilterContext(tf=buf))
    poly = vertices(CONCAVE, 0.1)
    for i in range(len(batch)):
        want = polygon_reference(scan_row(batch, i), frame, ref, poly, invert)
        assert out.ok[i] == (want is not None)
        if want is not None:
            np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))
    assert np.isnan(out.ranges[out.ok]).sum() > np.isnan(batch.ranges[out.ok]).sum()


def test_empty_polygon_matches_nothing():
    rng = np.random.default_rng(0)
    batch = make_batch([random_scan(rng, 50)])
    out = build(chain("LaserScanPolygonFilter", [], "laser")).update(batch, FilterContext())
    np.testing.assert_array_equal(out.ranges, batch.ranges)
    out = build(chain("LaserScanPolygonFilter", [], "laser", invert=True)).update(batch, FilterContext())
    lo, hi = batch.range_min[0], batch.range_max[0]
    projected = (batch.ranges >= lo) & (batch.ranges < hi)
    assert (np.isnan(out.ranges) == (projected | np.isnan(batch.ranges))).all()


def static_reference(row, frame, ref, polygon, invert, polygon_frame):
    """StaticLaserScanPolygonFilter: the polygon moved into the laser frame, then every beam tested."""
    tf = ref.lookup(row["frame_id"], polygon_frame, row["sec"] * 10**9 + row["nsec"])
    if tf is None:
        return None
    moved = []
    for x, y in polygon:
        p = rotate(tf[1], (x, y, 0.0))
        moved.append((f32(p[0] + tf[0][0]), f32(p[1] + tf[0][1])))
    out = list(row["ranges"])
    for i, r in enumerate(row["ranges"]):
        angle = row["angle_min"] + i * row["angle_increment"]
        x, y = f32(math.cos(angle) * r), f32(math.sin(angle) * r)
        if in_polygon(x, y, moved) != invert:
            out[i] = math.nan
    return out


@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("frame", ["laser", "base_link", "odom"])
def test_static_polygon_filter_matches_the_cpp_loop(frame, invert):
    rng = np.random.default_rng(9)
    buf, ref = buffers(moving=True)
    rows = [random_scan(rng, 240, nsec=k * 25_000_000) for k in range(4)]
    batch = make_batch(rows)
    filt = build(chain("StaticLaserScanPolygonFilter", SQUARE, frame, invert))
    out = filt.update(batch, FilterContext(tf=buf))
    want = static_reference(scan_row(batch, 0), frame, ref, vertices(SQUARE), invert, frame)
    assert out.ok.all()
    for i in range(len(batch)):  # every scan uses the polygon moved with the first scan's transform
        row = scan_row(batch, i)
        row["sec"], row["nsec"] = int(batch.stamp_sec[0]), int(batch.stamp_nsec[0])
        want = static_reference(row, frame, ref, vertices(SQUARE), invert, frame)
        np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))


def test_static_polygon_waits_for_its_transform_and_keeps_one_per_frame():
    rng = np.random.default_rng(1)
    buf, _ = buffers(moving=True)
    rows = [
        random_scan(rng, 90, sec=90),
        random_scan(rng, 90, sec=100),
        random_scan(rng, 90, sec=100, frame="base_link"),
    ]
    filt = build(chain("StaticLaserScanPolygonFilter", SQUARE, "odom"))
    out = filt.update(make_batch(rows), FilterContext(tf=buf))
    assert out.ok.tolist() == [False, True, True]  # at 90 s odom is unknown: that scan fails, the next one sets it
    assert set(filt.in_frame) == {"laser", "base_link"}
    later = filt.update(make_batch([random_scan(rng, 90, sec=200)]), FilterContext(tf=TransformBuffer()))
    assert later.ok.all()  # transformed once: no lookup any more


def test_static_polygon_ignores_range_limits():
    row = beams_at_zero([math.inf, 0.01, 20.0, math.nan, 1.0])
    poly = [[-1.0, -1.0], [30.0, -1.0], [30.0, 1.0], [-1.0, 1.0]]
    out = build(chain("StaticLaserScanPolygonFilter", poly, "laser")).update(make_batch([row]), FilterContext())
    assert np.isnan(out.ranges[0]).tolist() == [False, True, True, True, True]
    out = build(chain("StaticLaserScanPolygonFilter", poly, "laser", invert=True)).update(
        make_batch([row]), FilterContext()
    )
    assert np.isnan(out.ranges[0]).tolist() == [True, False, False, True, False]


def test_configuration_errors():
    with pytest.raises(ScanbatchError, match="at least 3"):
        build(chain("LaserScanPolygonFilter", [[0, 0], [1, 1]], "laser"))
    with pytest.raises(ScanbatchError, match="polygon_frame"):
        build("scan_filter_chain:\n- name: p\n  type: laser_filters/LaserScanPolygonFilter\n  params: {polygon: []}\n")
    with pytest.raises(ScanbatchError, match="'polygon'"):
        build("- name: p\n  type: laser_filters/StaticLaserScanPolygonFilter\n  params: {polygon_frame: a}")
    filt = build(chain("StaticLaserScanPolygonFilter", '"[[0, 0], [1, 0], [0, 1]]"', "base_link"))
    assert filt.tf_frames() == ("base_link",) and filt.params.transform_timeout == 5.0


@pytest.mark.parametrize("invert", [False, True])
def test_a_one_beam_scan_is_never_inside_like_the_cpp(invert):
    """laser_geometry projects the only beam to NaN, which the crossing test never finds inside."""
    rng = np.random.default_rng(12)
    buf, ref = buffers(moving=True)
    huge = [[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]]
    rows = [random_scan(rng, 1, nsec=k * 20_000_000, time_increment=0.001) for k in range(4)]
    for row, r in zip(rows, [0.5, math.nan, 0.0, 10.0]):
        row["ranges"] = [r]
    batch = make_batch(rows)
    out = build(chain("LaserScanPolygonFilter", huge, "odom", invert)).update(batch, FilterContext(tf=buf))
    for i in range(len(batch)):
        want = polygon_reference(scan_row(batch, i), "odom", ref, vertices(huge), invert)
        np.testing.assert_array_equal(out.ranges[i], np.array(want, np.float32))
    assert out.ok.all() and np.isnan(out.ranges[:, 0]).tolist() == [invert, True, False, False]


def test_a_scan_stamped_zero_asks_for_the_latest_transforms():
    rng = np.random.default_rng(13)
    buf, ref = buffers(moving=True)
    rows = [random_scan(rng, 120, sec=0, nsec=0, time_increment=0.0), random_scan(rng, 120, sec=0, time_increment=1e-3)]
    batch = make_batch(rows)
    out = build(chain("LaserScanPolygonFilter", CONCAVE, "odom")).update(batch, FilterContext(tf=buf))
    assert out.ok.tolist() == [True, False]  # the second waits for 120 ms after the epoch
    want = polygon_reference(scan_row(batch, 0), "odom", ref, vertices(CONCAVE), False)
    np.testing.assert_array_equal(out.ranges[0], np.array(want, np.float32))
