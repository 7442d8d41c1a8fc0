"""Run-time parameter changes (``ScanFilter.reconfigure``) with the C++ reconfigure callbacks' side effects: a
reconfigured filter filters as one configured with the new values, except where the callback differs from
configure() (shadows' unclamped angles, polygon padding), which is checked against the C++'s arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from chain_run import configure, same_bits
from tf_reference import f32

from scanbatch.filters.base import FilterContext
from scanbatch.filters.kernels import libm
from scanbatch.simulate import simulate_scans
from scanbatch.tf.buffer import TransformBuffer
from scanbatch.tf.messages import TransformRecord

BATCH = simulate_scans(12, beams=360, seed=3)
BOX = {
    "box_frame": "base_link",
    "min_x": -1.0,
    "max_x": 1.0,
    "min_y": -1.0,
    "max_y": 1.0,
    "min_z": -1.0,
    "max_z": 1.0,
    "invert": False,
}


def output(filt, batch=BATCH):
    return filt.update(batch, FilterContext())


@pytest.mark.parametrize("flavour", ["ros1", "ros2"])
@pytest.mark.parametrize(
    ("kind", "before", "after"),
    [
        (
            "LaserScanRangeFilter",
            {"lower_threshold": 0.5},
            {"lower_threshold": 1.5, "upper_threshold": 3.0, "lower_replacement_value": 0.0},
        ),
        ("LaserScanIntensityFilter", {"lower_threshold": 10.0}, {"lower_threshold": 40.0, "upper_threshold": 90.0}),
        (
            "LaserScanSectorFilter",
            {"angle_min": -0.5, "angle_max": 0.5},
            {"angle_min": 1.0, "angle_max": 2.0, "range_max": 3.0},
        ),
        (
            "LaserScanSpeckleFilter",
            {"filter_type": 0, "max_range": 2.0, "max_range_difference": 0.1, "filter_window": 2},
            {"filter_type": 1, "max_range": 4.0, "max_range_difference": 0.3, "filter_window": 3},
        ),
        (
            "ScanShadowsFilter",
            {"min_angle": 10.0, "max_angle": 170.0, "window": 1, "neighbors": 0},
            {"min_angle": 5.0, "max_angle": 175.0, "window": 3, "neighbors": 2, "remove_shadow_start_point": True},
        ),
    ],
)
def test_a_reconfigured_filter_filters_as_one_configured_so(flavour: str, kind: str, before: dict, after: dict) -> None:
    filt = configure(f"laser_filters/{kind}", before, flavour)
    output(filt)  # tables built for the old values
    assert filt.reconfigure(after) == {}
    fresh = configure(f"laser_filters/{kind}", {**before, **after}, flavour)
    got, want = output(filt), output(fresh)
    assert same_bits(got.ranges, want.ranges) and same_bits(got.intensities, want.intensities)
    assert not same_bits(got.ranges, output(configure(f"laser_filters/{kind}", before, flavour)).ranges)


def test_noetic_intensity_takes_its_bools_and_ros2_lacks_them() -> None:
    noetic = configure("laser_filters/LaserScanIntensityFilter", {}, "ros1")
    assert noetic.reconfigure({"invert": True, "filter_override_intensity": True}) == {}
    assert noetic.params.invert and noetic.params.filter_override_intensity
    ros2 = configure("laser_filters/LaserScanIntensityFilter", {}, "ros2")
    assert ros2.runtime_parameters() == ("lower_threshold", "upper_threshold")
    assert ros2.reconfigure({"invert": True, "lower_threshold": 5.0}) == {
        "invert": "the ros2 LaserScanIntensityFilter has no parameter invert"
    }
    assert ros2.params.lower_threshold == 5.0


def test_box_takes_a_new_frame_at_the_next_scan() -> None:
    box = configure("laser_filters/LaserScanBoxFilter", BOX)
    assert box.reconfigure({**BOX, "box_frame": "odom", "min_x": -0.5}) == {}
    assert box.tf_frames() == ("odom",) and box.params.min_x == -0.5


def test_wrong_types_and_parameters_not_taken_at_run_time_are_refused() -> None:
    box = configure("laser_filters/LaserScanBoxFilter", BOX)
    refused = box.reconfigure({"min_x": "far", "invert": 1, "max_x": 2, "transform_timeout": 1.0})
    assert refused == {
        "min_x": "'far' is not of the parameter's type (float)",
        "invert": "1 is not of the parameter's type (bool)",
        "transform_timeout": "the ros1 LaserScanBoxFilter has no parameter transform_timeout",
    }
    assert box.params.max_x == 2.0 and isinstance(box.params.max_x, float)  # a double takes an integer
    assert (box.params.min_x, box.params.invert) == (-1.0, False)
    median = configure(
        "laser_filters/LaserMedianFilter",
        {
            "internal_filter": [
                {"name": "m", "type": "filters/MultiChannelMedianFilterFloat", "params": {"number_of_observations": 3}}
            ]
        },
    )
    assert median.reconfigure({"internal_filter": []}) == {
        "internal_filter": "not a parameter the C++ filter takes at run time"
    }


def test_shadows_takes_run_time_angles_without_configures_clamp() -> None:
    params = {"min_angle": 10.0, "max_angle": 170.0, "window": 2, "neighbors": 1}
    filt = configure("laser_filters/ScanShadowsFilter", params)
    assert filt.reconfigure({"min_angle": 120.0, "max_angle": 30.0}) == {}
    # ScanShadowDetector::configure: |tanf(min)|, -|tanf(max)| of the float radians, no clamp into [0,90] / [90,180]
    assert filt.min_tan == abs(libm.tanf(np.float32(120.0 * math.pi / 180.0)))
    assert filt.max_tan == -abs(libm.tanf(np.float32(30.0 * math.pi / 180.0)))
    with pytest.warns(UserWarning, match="clamps"):
        clamped = configure("laser_filters/ScanShadowsFilter", {**params, "min_angle": 120.0, "max_angle": 30.0})
    assert clamped.params.min_angle == 90.0 and clamped.params.max_angle == 90.0
    assert not same_bits(output(filt).ranges, output(clamped).ranges)
    assert filt.reconfigure({"window": 10**7}) == {"window": "window 10000000 is outside 0..1048576"}


def test_speckle_refuses_what_it_cannot_run() -> None:
    filt = configure("laser_filters/LaserScanSpeckleFilter", {"filter_window": 3})
    refused = filt.reconfigure({"filter_window": 0, "filter_type": 2, "max_range": 5.0})
    assert refused == {
        "filter_window": "filter_window 0 makes the C++ read past its arrays",
        "filter_type": "filter_type 2 is neither 0 (Distance) nor 1 (RadiusOutlier)",
    }
    assert (filt.params.filter_window, filt.params.filter_type, filt.params.max_range) == (3, 0, 5.0)


SQUARE = [[-0.5, -0.5], [1.5, -0.5], [1.5, 0.8], [-0.5, 0.8]]
TRIANGLE = "[[2.0, 0.0], [0.0, 2.5], [-1.0, -1.0]]"


def polygon(kind: str = "LaserScanPolygonFilter", flavour: str = "ros1", padding: float = 0.1, frame="base_link"):
    params = {"polygon": SQUARE, "polygon_frame": frame, "polygon_padding": padding}
    return configure(f"laser_filters/{kind}", params, flavour)


def padded_again(vx: np.ndarray, vy: np.ndarray, padding: float) -> tuple[list[float], list[float]]:
    """padPolygon on float32 points: each coordinate moved by sign0(v) * padding, stored as float."""
    sign = lambda v: (v > 0) - (v < 0)  # noqa: E731
    return [f32(v + sign(v) * padding) for v in vx.tolist()], [f32(v + sign(v) * padding) for v in vy.tolist()]


def test_noetic_polygon_parses_the_string_then_pads_the_fresh_polygon() -> None:
    filt = polygon()
    config = {"polygon": TRIANGLE, "polygon_padding": 0.2, "invert": True}
    assert filt.reconfigure(config) == {}
    fresh = configure(
        "laser_filters/LaserScanPolygonFilter",
        {"polygon": TRIANGLE, "polygon_frame": "base_link", "polygon_padding": 0.2, "invert": True},
    )
    assert filt.vx.tolist() == fresh.vx.tolist() and filt.vy.tolist() == fresh.vy.tolist()
    assert filt.params.invert
    assert filt.reconfigure({**config, "invert": False}) == {}  # the whole config again: parsed again, padded once
    assert filt.vx.tolist() == fresh.vx.tolist()


def test_a_polygon_that_does_not_parse_leaves_the_previous_one_padded_again() -> None:
    for flavour in ("ros1", "ros2"):
        filt = polygon(flavour=flavour)
        vx, vy, before = filt.vx.copy(), filt.vy.copy(), filt.params.polygon
        refused = filt.reconfigure({"polygon": "[[1, 2], [3, 4]]", "polygon_padding": 0.1, "invert": False})
        assert set(refused) == {"polygon"} and "keeps the previous polygon and pads it again" in refused["polygon"]
        assert (filt.vx.tolist(), filt.vy.tolist()) == padded_again(vx, vy, 0.1)
        assert filt.params.polygon == before


def test_ros2_polygon_pads_after_every_call_and_takes_a_new_frame() -> None:
    filt = polygon(flavour="ros2")
    vx, vy = filt.vx.copy(), filt.vy.copy()
    assert filt.reconfigure({"invert": True}) == {}  # no new polygon: the padded one padded once more
    assert (filt.vx.tolist(), filt.vy.tolist()) == padded_again(vx, vy, 0.1)
    assert filt.reconfigure({"polygon_frame": "odom"}) == {}
    assert filt.tf_frames() == ("odom",)
    fresh = configure(
        "laser_filters/LaserScanPolygonFilter",
        {"polygon": TRIANGLE, "polygon_frame": "odom", "polygon_padding": 0.1},
        "ros2",
    )
    assert filt.reconfigure({"polygon": TRIANGLE}) == {}  # a new polygon: padded once
    assert filt.vx.tolist() == fresh.vx.tolist() and filt.vy.tolist() == fresh.vy.tolist()
    noetic = polygon()
    assert noetic.reconfigure({"polygon_frame": "odom"}) == {
        "polygon_frame": "not a parameter the C++ filter takes at run time"
    }


def test_static_polygon_is_moved_again_after_a_call() -> None:
    buffer = TransformBuffer()
    buffer.set_transform(TransformRecord("base_link", "laser", 0, (0.25, -0.5, 0.0), (0.0, 0.0, 0.0, 1.0)), static=True)
    context = FilterContext(tf=buffer)
    scan = BATCH.select(slice(0, 1))
    for flavour in ("ros1", "ros2"):
        filt = polygon("StaticLaserScanPolygonFilter", flavour)
        filt.update(scan, context)
        moved = filt.in_frame["laser"]
        assert moved[0].tolist() == [f32(v - 0.25) for v in filt.vx.tolist()]
        if flavour == "ros1":  # the whole config: the string parsed anew, padded, moved into the laser frame anew
            assert filt.reconfigure({"polygon": TRIANGLE, "polygon_padding": 0.1, "invert": False}) == {}
            fresh = configure(
                "laser_filters/StaticLaserScanPolygonFilter",
                {"polygon": TRIANGLE, "polygon_frame": "base_link", "polygon_padding": 0.1},
            )
            assert filt.in_frame == {} and filt.vx.tolist() == fresh.vx.tolist()
        else:  # ROS 2 pads the polygon it holds, already in the laser frame, and moves it once more (as the C++)
            assert filt.reconfigure({"invert": True}) == {}
            assert filt.in_frame == {}
            assert (filt.vx.tolist(), filt.vy.tolist()) == padded_again(*moved, 0.1)
            filt.update(scan, context)
            assert filt.in_frame["laser"][0].tolist() == [f32(v - 0.25) for v in filt.vx.tolist()]


def test_the_catalogue_lists_the_run_time_parameters() -> None:
    from scanbatch.filters.catalog import catalog, catalog_text, find_entries

    entries = {e["type"]: e for e in catalog()}
    assert entries["laser_filters/ScanShadowsFilter"]["reconfigurable"] == [
        "min_angle",
        "max_angle",
        "window",
        "neighbors",
        "remove_shadow_start_point",
    ]
    assert entries["laser_filters/LaserScanMaskFilter"]["reconfigurable"] == []
    text = catalog_text(find_entries(catalog(), "LaserScanPolygonFilter"))
    assert (
        "  Taken at run time (dynamic_reconfigure; --replay-params): polygon, polygon_padding, invert, "
        "polygon_frame (ROS 2)" in text.splitlines()
    )
