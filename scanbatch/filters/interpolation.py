"""InterpolationFilter: fill runs of out-of-range readings with the mean of the readings around them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.chain.registry import register
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class InterpolationParams:
    pass


@register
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

    Every run is found at once (flat indices of the invalid beams, split into runs), so there is no
    loop over beams.
    """

    type_names = ("laser_filters/InterpolationFilter",)
    Params = InterpolationParams
    differences = (
        "None: the C++ quirks are kept (NaN counts as valid and propagates into the next run, a leading run "
        "averages with range_max - 0.01, a trailing run with the stale next reading of the run before it)."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        n, beams = ranges.shape
        invalid = (ranges <= batch.range_min[:, None]) | (ranges >= batch.range_max[:, None])
        pos = np.flatnonzero(invalid)
        if not pos.size:
            return batch
        flat = ranges.ravel()
        row, col = np.divmod(pos, beams)
        starts = np.ones(pos.size, bool)
        starts[1:] = (pos[1:] != pos[:-1] + 1) | (col[1:] == 0)
        last = np.append(starts[1:], True)  # the last beam of each run
        first_pos, last_pos = pos[starts], pos[last]
        run_row, first_col, last_col = row[starts], col[starts], col[last]
        fallback = batch.range_max[run_row].astype(np.float64) - 0.01

        previous = np.where(first_col > 0, flat[np.maximum(first_pos - 1, 0)], fallback)
        following = flat[np.minimum(last_pos + 1, flat.size - 1)].astype(np.float64)
        trailing = last_col == beams - 1
        if trailing.any():
            # The C++ keeps next_valid_range from the run before (same scan): the reading right after it.
            k = np.flatnonzero(trailing)
            has_before = (k > 0) & (run_row[np.maximum(k - 1, 0)] == run_row[k])
            stale = flat[np.minimum(last_pos[np.maximum(k - 1, 0)] + 1, flat.size - 1)]
            following[k] = np.where(has_before, stale, fallback[k])
        mean = ((previous + following) / 2.0).astype(np.float32)

        out = flat.copy()
        out[pos] = np.repeat(mean, np.diff(np.append(np.flatnonzero(starts), pos.size)))
        return batch.replace(ranges=out.reshape(n, beams))
