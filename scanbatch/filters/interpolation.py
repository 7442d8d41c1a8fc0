"""InterpolationFilter: fill runs of out-of-range readings with the mean of the readings around them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class InterpolationParams:
    pass


class InterpolationFilter(ScanFilter):
    """Replace each run of invalid ranges with the mean of the valid readings before and after it.

    A reading is invalid when ``r <= range_min`` or ``r >= range_max`` (so ±inf are invalid), compared
    in float as the C++ does. Like the C++ (the same code in Noetic and ROS 2), and on purpose:

    - NaN is *not* invalid (both comparisons are false): it passes unchanged and becomes the "previous
      valid reading", so a run right after a NaN becomes NaN;
    - a run at the start of the scan averages with ``range_max - 0.01`` (in double);
    - a run at the end of the scan averages with the *stale* "next valid reading" left by the previous
      run of the same scan (the first reading after it), or ``range_max - 0.01`` if there was none;
    - the mean is ``(previous + next) / 2`` in double, rounded once to float.

    Every run of every scan is found at once (the first and last invalid beam of each, from the mask's
    edges), its mean taken from the beams around it and spread over it with ``np.repeat``.
    """

    type_names = ("laser_filters/InterpolationFilter",)
    Params = InterpolationParams
    differences = (
        "None: the C++ quirks are kept (NaN counts as valid and propagates into the next run, a leading run "
        "averages with range_max - 0.01, a trailing run with the stale next reading of the run before it)."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        invalid = (ranges <= batch.range_min[:, None]) | (ranges >= batch.range_max[:, None])
        if not invalid.any():
            return batch
        before = np.zeros_like(invalid)  # the beam before is invalid too (same scan)
        before[:, 1:] = invalid[:, :-1]
        after = np.zeros_like(invalid)
        after[:, :-1] = invalid[:, 1:]
        first = np.flatnonzero(invalid & ~before)  # flat index of the first and last beam of each run
        last = np.flatnonzero(invalid & ~after)
        runs_of_scan = np.searchsorted(first, np.arange(len(ranges) + 1) * ranges.shape[1])
        per_scan = np.diff(runs_of_scan)
        last_run = runs_of_scan[1:] - 1  # each scan's last run (its first: runs_of_scan[:-1])

        flat = ranges.ravel()
        previous = flat[first - 1].astype(np.float64)  # from the scan before for a leading run: replaced below
        following = np.take(flat, last + 1, mode="clip").astype(np.float64)  # the same for a trailing run
        fallback = batch.range_max.astype(np.float64) - 0.01
        lead = np.flatnonzero(invalid[:, 0])
        previous[runs_of_scan[lead]] = fallback[lead]
        trail = np.flatnonzero(invalid[:, -1])
        if trail.size:
            # The C++ keeps next_valid_range from the run before in the scan: the reading right after it.
            k = last_run[trail]
            stale = np.take(flat, last[k - 1] + 1, mode="clip")  # k - 1 < 0 only where per_scan is 1
            following[k] = np.where(per_scan[trail] > 1, stale, fallback[trail])
        mean = ((previous + following) / 2.0).astype(np.float32)

        out = ranges.copy()
        out.ravel()[np.flatnonzero(invalid)] = np.repeat(mean, last - first + 1)  # faster than a mask here
        return batch.replace(ranges=out)
