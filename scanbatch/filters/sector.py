"""LaserScanSectorFilter: blank the beams inside (or outside) a circle sector."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter, at_least, at_most
from scanbatch.filters.kernels.angular import (
    TWO_PI,
    beam_angles,
    clear_beams,
    clear_spans,
    per_scan,
    removal_value,
    spans_of,
)
from scanbatch.filters.params import param
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class SectorParams:
    angle_min: float = param(0.0, "the sector starts here (radians; counter-clockwise to angle_max)")
    angle_max: float = param(0.0, "the sector ends here (radians); below angle_min, the sector wraps through pi")
    range_min: float = param(0.0, "the sector holds ranges > this (meters)")
    range_max: float = param(100000.0, "the sector holds ranges < this (meters)")
    clear_inside: bool = param(True, "blank the beams inside the sector (false: outside it)")
    invert: bool = param(False, "blank outside the sector whatever clear_inside says")


class LaserScanSectorFilter(ScanFilter):
    """Blank the beams inside (clear_inside) or outside a circle sector: range -> range_max + 1, intensity -> 0.

    As sector_filter.cpp: beam angles are the double accumulation from angle_min, and a beam is inside
    when ``0 < angle - angle_min < angle_max - angle_min`` (2 pi added to both deltas where they are
    negative, when angle_max < angle_min) and ``range_min < range < range_max``, all strict. Beam angles
    are not normalised. NaN ranges are never inside, so clearing outside blanks them. invert forces
    clear_inside to false.
    """

    type_names = ("laser_filters/LaserScanSectorFilter",)
    Params = SectorParams
    reconfigurable = ("angle_min", "angle_max", "range_min", "range_max", "clear_inside", "invert")  # SectorFilter.cfg
    differences = (
        "Not on the ros2 branch: a ROS 2 chain gets the Noetic filter. Defaults are SectorFilter.cfg's; as in "
        "Noetic, YAML values outside the cfg limits are used as given (the C++ does not clamp them). A "
        "non-bool clear_inside or invert, which the C++ silently ignores, is refused."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        p = self.params
        angles, rows, _ = beam_angles(batch)
        delta = angles[:, : batch.beams] - p.angle_min
        width = p.angle_max - p.angle_min
        if p.angle_max < p.angle_min:
            width += TWO_PI
            delta = np.where(delta < 0, delta + TWO_PI, delta)
        in_angle = (delta > 0) & (delta < width)
        lo, hi = at_most(p.range_min), at_least(p.range_max)
        clear_inside = p.clear_inside and not p.invert
        value = removal_value(batch)
        if len(in_angle) == 1:  # one geometry: work on the sector's columns only
            in_spans, out_spans = spans_of(in_angle[0]), spans_of(~in_angle[0])
            if in_spans is not None and out_spans is not None:
                if clear_inside:
                    return clear_spans(batch, value, [(in_spans, lambda r: (r > lo) & (r < hi))])
                return clear_spans(batch, value, [(out_spans, None), (in_spans, lambda r: ~((r > lo) & (r < hi)))])
        ranges = batch.ranges
        inside = per_scan(in_angle, rows) & (ranges > lo) & (ranges < hi)
        return clear_beams(batch, inside if clear_inside else ~inside, value)
