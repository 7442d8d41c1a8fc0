"""The helpers the angular filters share: beam angles, column spans, clearing beams."""

from __future__ import annotations

import math

import numpy as np
from angular_oracle import batch_of, bits, f32, scan

from scanbatch.filters.kernels.angular import beam_angles, clear_beams, clear_spans, removal_value, spans_of


def loop_angles(angle_min: float, increment: float, beams: int) -> list[float]:
    """The C++ loop: a double started at the float angle_min, plus the float increment once per beam."""
    angle, out = f32(angle_min), []
    for _ in range(beams + 1):
        out.append(angle)
        angle += f32(increment)
    return out


def test_beam_angles_are_the_sequential_double_sums():
    # 1000 + k * 1e-9 rounds at almost every step: any other summation order gives other values
    cases = [(1000.0, 1e-9), (-3.1415927, 0.0058123823), (2.3561945, -0.04759989), (0.1, 0.1), (-1e-30, 3e-8)]
    scans = [scan([1.0] * 2000, angle_min=a, angle_increment=d) for a, d in cases]
    angles, rows, _ = beam_angles(batch_of(scans))
    assert len(angles) == len(cases) and sorted(rows.tolist()) == list(range(len(cases)))
    for j, (a, d) in enumerate(cases):
        assert angles[rows[j]].tolist() == loop_angles(a, d, 2000), (a, d)
    pairwise = np.float64(f32(1000.0)) + np.arange(2001) * np.float64(f32(1e-9))
    assert angles[rows[0]].tolist() != pairwise.tolist()  # the test can tell the orders apart


def test_scans_sharing_a_geometry_share_a_row():
    scans = [scan([1.0, 2.0], angle_min=a, angle_increment=0.5) for a in (0.1, 0.2, 0.1, -0.0, 0.0)]
    angles, rows, first = beam_angles(batch_of(scans))
    assert len(angles) == 4  # -0.0 and 0.0 differ in their bits, and so may the C++ output
    assert rows[0] == rows[2] and len({rows[1], rows[3], rows[4], rows[0]}) == 4
    assert [rows[i] for i in first] == list(range(4))
    one = beam_angles(batch_of([scan([1.0, 2.0])] * 3))
    assert len(one.angles) == 1 and one.rows.tolist() == [0, 0, 0]


def test_spans_of():
    assert spans_of(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert spans_of(np.array([1, 1], bool)) == [(0, 2)]
    assert spans_of(np.zeros(3, bool)) == []
    assert spans_of(np.tile([True, False], 20)) is None  # 20 spans > limit


def test_removal_value_is_a_double_sum_stored_as_float():
    s = scan([1.0], range_max=16777216.0)  # 2**24 + 1 is not a float: it rounds to even, 2**24
    assert removal_value(batch_of([s])).tolist() == [16777216.0]
    s = scan([1.0], range_max=0.1)
    assert removal_value(batch_of([s]))[0] == np.float32(np.float64(np.float32(0.1)) + 1.0)


def test_clear_spans_equals_clear_beams_with_a_mask():
    rng = np.random.default_rng(4)
    for k in (0, 5, 12, 15):
        batch = batch_of([scan(rng.uniform(0, 9, 12), rng.uniform(0, 9, k)) for _ in range(3)])
        row = rng.random(12) < 0.4
        value = removal_value(batch)
        by_mask = clear_beams(batch, row[None, :], value)
        by_spans = clear_spans(batch, value, [(spans_of(row), None)])
        assert bits(by_mask.ranges) == bits(by_spans.ranges) and bits(by_mask.intensities) == bits(by_spans.intensities)
        full = clear_beams(batch, np.repeat(row[None, :], 3, axis=0), value)  # the per-scan mask path
        assert bits(full.ranges) == bits(by_spans.ranges) and bits(full.intensities) == bits(by_spans.intensities)
        near = clear_spans(batch, math.nan, [(spans_of(row), lambda r: r < 4.0)])
        want = clear_beams(batch, row[None, :] & (batch.ranges < 4.0), math.nan)
        assert bits(near.ranges) == bits(want.ranges) and bits(near.intensities) == bits(want.intensities)
        assert batch.ranges is not near.ranges  # a copy: the input is never written
