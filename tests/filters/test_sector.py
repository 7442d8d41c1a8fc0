"""LaserScanSectorFilter against a plain-Python transcription of sector_filter.cpp."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from angular_oracle import assert_same, batch_of, check_parity_bits, scan, sector
from conftest import PARITY

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.filters.registry import build_filter
from scanbatch.filters.spec import FilterSpec

SECTOR = "laser_filters/LaserScanSectorFilter"
DEFAULTS = {"angle_min": 0.0, "angle_max": 0.0, "range_min": 0.0, "range_max": 100000.0}


def check(scans, flavour="ros1", **params):
    filt = build_filter(FilterSpec("sec", SECTOR, params, True, "chain.yaml", 1), flavour)
    out = filt.update(batch_of(scans), FilterContext())
    args = {**DEFAULTS, **params}
    for j, s in enumerate(scans):
        assert_same(out, j, sector(s, **args), f"scan {j} {params}")
    return out


def test_clear_inside_values():
    s = scan([1, 2, math.nan, 4, 5, 0.5], [1, 2, 3, 4, 5, 6], angle_min=-1.0, angle_increment=0.4, range_max=10.0)
    # angles -1 -0.6 -0.2 0.2 0.6 1.0; sector (-0.5, 0.7) x (0.8, 4.5): beams 3 (0.2, r4) and 4? r5 >= 4.5 no
    out = check([s], angle_min=-0.5, angle_max=0.7, range_min=0.8, range_max=4.5)
    assert np.isnan(out.ranges[0, 2])
    assert out.ranges[0].tolist()[3:] == [11.0, 5.0, 0.5]
    assert out.intensities.tolist() == [[1, 2, 3, 0, 5, 6]]


def test_clear_outside_blanks_nan_too():
    s = scan([1, 2, math.nan, 4], [1, 2, 3, 4], angle_min=-1.0, angle_increment=0.5)
    out = check([s], angle_min=-0.75, angle_max=0.75, range_max=100.0, clear_inside=False)
    assert out.ranges.tolist() == [[11, 2, 11, 4]]  # NaN is never inside, so clearing outside takes it
    assert out.intensities.tolist() == [[0, 2, 0, 4]]


def test_invert_overrides_clear_inside():
    s = scan([1, 2, 3, 4], angle_min=-1.0, angle_increment=0.5)
    a = check([s], angle_min=-0.75, angle_max=0.75, invert=True)
    b = check([s], angle_min=-0.75, angle_max=0.75, clear_inside=False)
    assert a.ranges.tolist() == b.ranges.tolist() == [[11, 2, 3, 4]]


def test_defaults_are_the_cfg_defaults_an_empty_sector():
    s = scan([1, 2, 3], angle_min=-0.5, angle_increment=0.5)
    assert check([s]).ranges.tolist() == [[1, 2, 3]]  # angle_min == angle_max: nothing inside
    assert check([s], invert=True).ranges.tolist() == [[11, 11, 11]]


def test_strict_comparisons_at_exact_boundaries():
    s = scan([1, 2, 3, 4, 5], angle_min=-0.5, angle_increment=0.25)  # -0.5 -0.25 0 0.25 0.5
    out = check([s], angle_min=-0.25, angle_max=0.25, range_min=2.0, range_max=4.0)
    assert out.ranges.tolist() == [[1, 2, 11, 4, 5]]  # only angle 0 with range 3: both strict
    out = check([s], angle_min=-1.0, angle_max=1.0, range_min=3.0, range_max=3.0)
    assert out.ranges.tolist() == [[1, 2, 3, 4, 5]]


def test_wraparound_and_clockwise():
    circle = scan([1.0] * 12, angle_min=-math.pi, angle_increment=math.pi / 6)
    out = check([circle], angle_min=2.5, angle_max=-2.5)  # through pi: -pi, -5 pi / 6 and 5 pi / 6
    assert (out.ranges[0] == np.float32(11)).tolist() == [True, True] + [False] * 9 + [True]
    clockwise = scan([1.0] * 12, angle_min=math.pi, angle_increment=-math.pi / 6)
    check([clockwise], angle_min=2.5, angle_max=-2.5)
    check([clockwise], angle_min=-0.6, angle_max=0.6, clear_inside=False)


def test_angles_beyond_pi_are_not_normalised():
    s = scan([1.0] * 6, angle_min=2.5, angle_increment=0.5)  # 2.5 .. 5.0
    out = check([s], angle_min=-2.0, angle_max=-1.0)  # 4.5 is -1.78 on the circle, but the C++ never wraps it
    assert (out.ranges[0] == np.float32(1)).all()


@pytest.mark.parametrize("flavour", ["ros1", "ros2"])
def test_random_scans_match_the_cpp_loop(flavour):
    rng = np.random.default_rng(11)
    for _ in range(60):
        beams = int(rng.integers(0, 40))
        k = int(rng.choice([0, beams, max(beams - 5, 0), beams + 1]))
        scans = [
            scan(
                np.where(rng.random(beams) < 0.1, np.nan, rng.uniform(-1, 12, beams)),
                rng.uniform(0, 100, k),
                angle_min=float(rng.uniform(-3.5, 3.5)),
                angle_increment=float(rng.choice([rng.uniform(0.01, 0.3), -rng.uniform(0.01, 0.3), math.nan])),
                range_max=float(rng.choice([10.0, 25.5])),
            )
            for _ in range(int(rng.integers(1, 4)))
        ]
        a_min, a_max = (float(x) for x in rng.uniform(-3.3, 3.3, 2))
        r_min, r_max = sorted(float(x) for x in rng.uniform(0, 12, 2))
        for clear_inside in (True, False):
            check(
                scans, flavour, angle_min=a_min, angle_max=a_max, range_min=r_min, range_max=r_max,
                clear_inside=clear_inside, invert=bool(rng.random() < 0.2),
            )  # fmt: skip


def test_parameters_are_type_checked():
    with pytest.raises(ScanbatchError, match="'clear_inside' must be true or false"):
        build_filter(FilterSpec("sec", SECTOR, {"clear_inside": 1}, True, "c.yaml", 1), "ros1")
    with pytest.raises(ScanbatchError, match="'angle_min' must be a number"):
        build_filter(FilterSpec("sec", SECTOR, {"angle_min": "a"}, True, "c.yaml", 1), "ros1")


@pytest.mark.parametrize(
    "name",
    ["sector_clear_inside", "sector_clear_outside", "sector_negative_increment", "sector_wraparound",
     "sector_wraparound_outside"],
)  # fmt: skip
def test_parity_vectors_bit_for_bit(name):
    check_parity_bits(json.loads((PARITY / f"{name}.json").read_text()))
