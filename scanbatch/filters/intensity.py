"""LaserScanIntensityFilter: invalidate beams whose intensity is at or outside two thresholds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter, at_least, at_most
from scanbatch.filters.params import param
from scanbatch.flavour import ROS1
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class IntensityParams:
    lower_threshold: float = param(8000.0, "intensities <= this are filtered")
    upper_threshold: float = param(100000.0, "intensities >= this are filtered")
    invert: bool = param(False, "filter the beams inside the thresholds instead", flavours=(ROS1,))
    filter_override_range: bool = param(True, "set the range of filtered beams to NaN", flavours=(ROS1,))
    filter_override_intensity: bool = param(False, "set filtered intensities to 0 and kept ones to 1", flavours=(ROS1,))
    disp_histogram: int = param(1, "ROS 2's per-scan intensity histogram printout: accepted and ignored")


class LaserScanIntensityFilter(ScanFilter):
    """Set the range to NaN where intensity <= lower_threshold or >= upper_threshold."""

    type_names = ("laser_filters/LaserScanIntensityFilter",)
    Params = IntensityParams
    reconfigurable = (  # IntensityFilter.cfg
        "lower_threshold",
        "upper_threshold",
        "invert",
        "filter_override_range",
        "filter_override_intensity",
    )
    differences = (
        "invert, filter_override_range and filter_override_intensity exist in Noetic only (a ROS 2 chain that sets "
        "them is refused). disp_histogram (ROS 2) is accepted in both and prints nothing. Only the first "
        "min(len(ranges), len(intensities)) beams are examined, as in the C++; NaN intensities are never filtered "
        "(with invert, always), and with filter_override_intensity they become 1."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        p = self.params
        n = min(batch.beams, batch.intensities.shape[1])
        if n == 0:
            return batch
        intensity = batch.intensities[:, :n]
        hit = (intensity <= at_most(p.lower_threshold)) | (intensity >= at_least(p.upper_threshold))
        if self.flavour != ROS1:
            return batch.replace(ranges=_nan_where(batch.ranges, hit))
        if p.invert:
            hit = ~hit
        changes = {}
        if p.filter_override_range:
            changes["ranges"] = _nan_where(batch.ranges, hit)
        if p.filter_override_intensity:
            intensities = batch.intensities.copy()
            intensities[:, :n] = np.where(hit, np.float32(0.0), np.float32(1.0))
            changes["intensities"] = intensities
        return batch.replace(**changes)


def _nan_where(ranges: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """``ranges`` with NaN where ``hit`` (which may cover only the first beams)."""
    out = ranges.copy()
    out[:, : hit.shape[1]][hit] = np.nan
    return out
