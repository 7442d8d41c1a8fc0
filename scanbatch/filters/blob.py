"""ScanBlobFilter: keep one point at the centre of each small blob of consecutive readings."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.params import param
from scanbatch.scan import ScanBatch

# A sum of float32 values whose total stays below 2**28 times the smallest nonzero one needs no
# rounding in double, so any summation order gives the C++'s sequential result bit for bit.
_EXACT_SPAN = 2.0**28
_SIGN = np.uint32(0x80000000)


@dataclass(frozen=True, kw_only=True)
class BlobParams:
    max_radius: float = param(
        doc="a blob is kept when its radius is below this (the C++ has a default of 0.1 but fails without it)",
        minimum=0.0,
    )
    min_points: int = param(
        doc="a blob needs more than this many readings (the C++ has a default of 5 but fails without it)",
        minimum=0,
    )


class ScanBlobFilter(ScanFilter):
    """Negate every range except the centre reading of each blob that is small enough.

    As the C++ (Noetic only; ROS 2 chains get the same behaviour): every range becomes ``-|r|``. A blob
    is a run of readings split only by negative or NaN ones (inf and -0.0 belong to blobs). A blob of
    more than ``min_points`` readings is measured with ``x = r`` and ``y = r * angle_increment``
    (float, not a projection): its centre is the mean (in double) and its radius the largest
    ``|centre - x|`` or ``|centre - y|``, NaN differences ignored. When the radius is below
    ``max_radius``, the reading at ``first + size / 2`` gets its ``|r|`` back.

    Runs are found from the transitions of the member mask and measured with ``reduceat``: sums in
    double (taken in the C++ order where rounding could make the order matter) and the smallest and
    largest member, where the largest deviation from the centre is reached.
    """

    type_names = ("laser_filters/ScanBlobFilter",)
    Params = BlobParams
    differences = (
        "Not in ROS 2's laser_filters: ROS 2 chains get the Noetic filter. max_radius and min_points are required, "
        "as in the C++ (whose defaults never apply). A negative min_points, which the C++ compares as unsigned so "
        "that no blob is ever kept, is refused, and so is a negative max_radius (no blob is ever kept either)."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        bits = ranges.view(np.uint32)
        # -|r| for every reading (the C++ writes -1.0 * fabs(r)), into a C-contiguous array whatever the input's layout
        out = np.bitwise_or(bits, _SIGN, out=np.empty(bits.shape, np.uint32))
        start, length = _runs(ranges >= 0)  # members: neither negative nor NaN
        big = length > self.params.min_points
        start, length = start[big], length[big]
        if start.size:
            inc = batch.angle_increment[start // batch.beams]
            with np.errstate(invalid="ignore", over="ignore"):  # inf * 0, inf - inf, overflow: as in the C++
                y = ranges * batch.angle_increment[:, None]
                kept = _radius(y, ranges, start, length, inc) < self.params.max_radius
            centre = start[kept] + length[kept] // 2
            out.reshape(-1)[centre] = bits.reshape(-1)[centre] & ~_SIGN  # |r|; out is C-contiguous: a view
        return batch.replace(ranges=out.view(np.float32))


def _runs(member: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat start index and length of every run of True in each row of ``member`` (runs never span rows)."""
    n, beams = member.shape
    padded = np.zeros((n, beams + 2), bool)
    padded[:, 1:-1] = member
    flat = padded.ravel()
    edges = np.flatnonzero(flat[1:] != flat[:-1]) + 1  # start, end, start, end, ... (padded flat)
    first, end = edges[0::2], edges[1::2]
    return first - 2 * (first // (beams + 2)) - 1, end - first


def _radius(y: np.ndarray, x: np.ndarray, start: np.ndarray, length: np.ndarray, inc: np.ndarray) -> np.ndarray:
    """The C++ blob radius of each run: the largest |centre - x| or |centre - y|, NaNs ignored, at least 0."""
    x, y = x.ravel(), y.ravel()
    bounds = np.empty(2 * start.size, np.int64)  # [start, end) of each run; the odd slots cover the gaps
    bounds[0::2], bounds[1::2] = start, start + length
    if bounds[-1] == x.size:
        bounds = bounds[:-1]

    def per_run(ufunc: np.ufunc, values: np.ndarray, **kw) -> np.ndarray:
        return ufunc.reduceat(values, bounds, **kw)[0::2]

    sum_x = per_run(np.add, x, dtype=np.float64)  # widened as reduceat goes: no double copy of the batch
    sum_y = per_run(np.add, y, dtype=np.float64)
    # Members are >= 0 or -0.0, whose bits order like int32 (-0.0 lowest): integer reductions are faster.
    low = per_run(np.minimum, x.view(np.int32)).view(np.float32)
    high = per_run(np.maximum, x.view(np.int32)).view(np.float32)
    tiny = low.astype(np.float64)  # the smallest nonzero member; a run holding a zero needs another look
    if (zero := low == 0).any():
        tiny[zero] = per_run(np.minimum, np.where(x > 0, x, np.float32(np.inf)))[zero]
    for k in np.flatnonzero(~(_exact(sum_x, tiny) & _exact(sum_y, tiny * np.abs(inc)))):
        run = slice(int(start[k]), int(start[k] + length[k]))  # rounding happens: sum in the C++ order
        sum_x[k] = np.cumsum(x[run], dtype=np.float64)[-1]
        sum_y[k] = np.cumsum(y[run], dtype=np.float64)[-1]
    centre_x, centre_y = sum_x / length, sum_y / length
    # |centre - v| is largest at the smallest or the largest v (rounding is monotonic), and y = r * inc
    # is monotonic in r, so the extremes of y are those of r times inc (swapped when inc < 0).
    ends_y = np.stack([low * inc, high * inc]).astype(np.float64)
    deviations = [centre_x - low, high - centre_x, centre_y - ends_y.min(0), ends_y.max(0) - centre_y]
    return np.fmax.reduce([*deviations, np.zeros(start.size)])  # NaN (inf - inf) ignored, like the C++ `<`


def _exact(total: np.ndarray, smallest: np.ndarray) -> np.ndarray:
    """Where a sum of same-signed floats needs no rounding in double, so its order cannot matter.

    Every addend is a multiple of the ulp of the smallest nonzero one (> smallest * 2**-24), and a double
    holds such multiples exactly up to 2**53 ulps; 2**28 leaves room for ``smallest`` being a bound.
    Non-finite sums are the same in every order too.
    """
    return ~np.isfinite(total) | (total == 0) | (np.abs(total) < smallest * _EXACT_SPAN)
