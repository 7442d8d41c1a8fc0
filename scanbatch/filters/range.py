"""LaserScanRangeFilter: replace ranges at or beyond two thresholds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter, at_least, at_most
from scanbatch.filters.params import param
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class RangeParams:
    lower_threshold: float = param(0.0, "ranges <= this get lower_replacement_value")
    upper_threshold: float = param(100000.0, "ranges >= this (and above lower_threshold) get upper_replacement_value")
    use_message_range_limits: bool = param(False, "use each scan's range_min/range_max as the thresholds")
    lower_replacement_value: float = param(
        0.0, "value for ranges at or below the lower threshold (Noetic's cfg default is 0, not NaN)", ros2=math.nan
    )
    upper_replacement_value: float = param(
        100000.0, "value for ranges at or above the upper threshold (Noetic's cfg default is 100000)", ros2=math.nan
    )


class LaserScanRangeFilter(ScanFilter):
    """Replace ranges <= lower_threshold or >= upper_threshold; NaN ranges pass unchanged."""

    type_names = ("laser_filters/LaserScanRangeFilter",)
    Params = RangeParams
    reconfigurable = (  # RangeFilter.cfg
        "lower_threshold",
        "upper_threshold",
        "use_message_range_limits",
        "lower_replacement_value",
        "upper_replacement_value",
    )
    differences = (
        "Noetic defaults both replacement values to its RangeFilter.cfg values (0 and 100000), ROS 2 to NaN; "
        "the chain's flavour picks. A non-bool use_message_range_limits (e.g. 1), which the C++ silently ignores, "
        "is refused."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        p = self.params
        ranges = batch.ranges
        if p.use_message_range_limits:
            below = ranges <= batch.range_min[:, None]
            above = ranges >= batch.range_max[:, None]
        else:
            below = ranges <= at_most(p.lower_threshold)
            above = ranges >= at_least(p.upper_threshold)
        out = ranges.copy()
        np.copyto(out, np.float32(p.upper_replacement_value), where=above)
        np.copyto(out, np.float32(p.lower_replacement_value), where=below)  # the C++ tests lower first
        return batch.replace(ranges=out)
