"""LaserScanSpeckleFilter: set to NaN the near ranges that no window of agreeing neighbours supports."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter, at_most
from scanbatch.filters.kernels import libm, pairs
from scanbatch.filters.params import REQUIRED, param
from scanbatch.flavour import Flavour
from scanbatch.scan import ScanBatch

DISTANCE, RADIUS_OUTLIER = 0, 1
_HALF_MAX = np.float32(np.finfo(np.float32).max / 2)  # 2 * r overflows beyond this


@dataclass(frozen=True, kw_only=True)
class SpeckleParams:
    filter_type: int = param(
        DISTANCE,
        "0 (Distance): a window is filter_window consecutive ranges, none NaN, each within max_range_difference of "
        "the first; 1 (RadiusOutlier): a window's first point has filter_window points within max_range_difference "
        "metres among the filter_window beams either side",
        ros2=REQUIRED,
        minimum=0,
        maximum=1,
    )
    max_range: float = param(2.0, "ranges above this are always kept", ros2=REQUIRED, minimum=0.0)
    max_range_difference: float = param(
        0.4,
        "Distance: largest range difference (m); RadiusOutlier: largest point distance (m)",
        ros2=REQUIRED,
        minimum=0.0,
    )
    filter_window: int = param(
        4, "Distance: ranges per window; RadiusOutlier: neighbours needed and beams searched", ros2=REQUIRED, minimum=1
    )


class LaserScanSpeckleFilter(ScanFilter):
    """Set to NaN every range <= max_range that lies in no valid window (Distance or RadiusOutlier test).

    A window starts at each beam i with i + filter_window <= beams; when it is valid, its
    filter_window beams are kept. Scans of filter_window + 1 beams or fewer fail (no output), as in
    the C++. The comparisons follow the C++ types: ``|r[j] - r[i]|`` in float32 against the double
    max_range_difference (so ``inf, inf`` agree: their difference is NaN); RadiusOutlier's distance is
    ``float(sqrt(double(r1)^2 + double(r2)^2 - float(2*r1*r2*cosf(float(y)*angle_increment))))``.
    """

    type_names = ("laser_filters/LaserScanSpeckleFilter",)
    Params = SpeckleParams
    reconfigurable = ("filter_type", "max_range", "max_range_difference", "filter_window")  # SpeckleFilter.cfg
    differences = (
        "filter_type is honoured as written. Noetic ignores it in YAML (it creates the validator only in its "
        "dynamic_reconfigure callback, with the .cfg default 0, before reading the parameters), so a Noetic chain "
        "with filter_type: 1 runs the Distance filter until a dynamic_reconfigure call; scanbatch runs RadiusOutlier, "
        "as ROS 2 and a reconfigured Noetic node do. Noetic falls back to the .cfg defaults (0, 2.0, 0.4, 4) for "
        "missing parameters and silently keeps them for a wrongly typed one (filter_window: 2.0); ROS 2 needs all "
        "four; scanbatch refuses a wrong type, filter_type outside 0..1, a negative max_range or max_range_difference "
        "and filter_window < 1 (with 0 the C++ reads, and Noetic writes, one past its arrays; Noetic then keeps "
        "every range, ROS 2 sets every range to NaN). Neither release clamps them: Noetic's .cfg limits apply "
        "only to a dynamic_reconfigure call, not to the YAML. The RadiusOutlier C++ reads ranges[i + y] before its "
        "bounds check (outside the array, value unused); scanbatch reads only inside the scan, same results. Scans "
        "of at most filter_window + 1 beams fail in both flavours (ROS 2 since 2.0.9; older ROS 2 releases had no such "
        "guard and underflowed size_t for scans shorter than filter_window - 1)."
    )

    def __init__(self, params: SpeckleParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        self.reconfigured(frozenset())

    def reconfigured(self, names: frozenset[str]) -> None:
        """The limits and tables of the parameters; the reconfigure callback also recreates the validator of
        filter_type (honoured from the start here: see ``differences``)."""
        self.limit = at_most(self.params.max_range_difference)  # float32 x <= limit  <=>  x <= the double
        self.squared_limit = _squared_limit(self.limit)
        self._tables = libm.IncrementTables()

    def refuse(self, name: str, value: Any) -> str | None:
        if name == "filter_window" and value < 1:
            return f"filter_window {value} makes the C++ read past its arrays"
        if name == "filter_type" and value not in (DISTANCE, RADIUS_OUTLIER):
            return f"filter_type {value} is neither 0 (Distance) nor 1 (RadiusOutlier)"
        if name in ("max_range", "max_range_difference") and not value >= 0:
            return f"{name} {value} is negative"
        return None

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        p = self.params
        window = p.filter_window
        n, beams = batch.ranges.shape
        if beams <= window + 1:  # the C++ logs "Scan ranges size is too small" and returns false
            return batch.failed(np.ones(n, bool))
        ranges = batch.ranges
        with np.errstate(invalid="ignore", over="ignore"):
            if p.filter_type == DISTANCE:
                valid = _distance_windows(ranges, window, self.limit)
            else:
                valid = self._radius_outlier_windows(ranges, batch.angle_increment)
        keep = _covered(valid, window)
        keep |= ranges > at_most(p.max_range)
        if keep.all():
            return batch
        out = ranges.copy()
        out.reshape(-1)[np.flatnonzero(~keep)] = np.nan
        return batch.replace(ranges=out)

    def _radius_outlier_windows(self, ranges: np.ndarray, increment: np.ndarray) -> np.ndarray:
        """(n, beams - window + 1): beam i has ``window`` points within the limit among i-window..i+window.

        The C++ stops counting once it has ``window`` neighbours; the verdict is the same as counting all.
        NaN neighbours are skipped; a NaN distance (NaN ranges, inf - inf) never counts.
        """
        window = self.params.filter_window
        n, beams = ranges.shape
        offsets = np.arange(-window, window + 1, dtype=np.float32)
        table, inverse = self._tables.lookup(increment, lambda inc: libm.cosf(offsets[None, :] * inc[:, None]))
        cosines = table[inverse]  # cosf(float(y) * angle_increment), a row per scan
        count = np.zeros(n * beams, np.uint8 if window < 128 else np.uint16)  # at most 2 * window
        flat = ranges.reshape(-1)
        for rows in pairs.blocks(n, beams):
            span = slice(rows.start * beams, rows.stop * beams)
            self._count_neighbours(flat[span], cosines[rows], beams, count[span])
        return count.reshape(n, beams)[:, : beams - window + 1] >= window

    def _count_neighbours(self, r: np.ndarray, cosines: np.ndarray, beams: int, count: np.ndarray) -> None:
        """Add to ``count`` the neighbours within the limit of each beam of a flat block of whole scans.

        ``float(sqrt(x)) <= limit`` is tested as ``0 <= x <= squared_limit`` on the double x under the
        root: the same verdict without the root. ``(2 * r1) * r2 == (2 * r2) * r1`` unless a doubling
        overflows, so when cosf(-y inc) == cosf(y inc) one distance serves both beams of a pair.
        """
        w = self.params.filter_window
        size = r.size
        squares = r.astype(np.float64)
        squares *= squares  # pow(r, 2): exact, a float32 squared fits a double
        twice = np.float32(2) * r
        magnitude = np.abs(r)
        symmetric = not np.any((magnitude > _HALF_MAX) & (magnitude < np.inf))
        product, total, root = np.empty(size, np.float32), np.empty(size, np.float64), np.empty(size, np.float64)
        hit, work = np.empty(size, bool), np.empty(size, bool)
        for y in range(1, min(w, beams - 1) + 1):
            here, there = pairs.pair(y, size)
            length = size - y
            forward = pairs.per_beam(cosines, w + y, beams)
            backward = pairs.per_beam(cosines, w - y, beams)
            both = symmetric and np.array_equal(forward, backward)
            wrapped = pairs.wrapped(y, size // beams, beams)
            t, s, x, h, a = product[:length], total[:length], root[:length], hit[:length], work[:length]
            np.add(squares[here], squares[there], out=s)  # pow(r1, 2) + pow(r2, 2), either order
            # beam k and its neighbour k + y (cosf(y inc)), then beam k + y and its neighbour k (cosf(-y inc))
            for first, second, cos, into in ((here, there, forward, here), (there, here, backward, there)):
                np.multiply(twice[first], r[second], out=t)
                factor = cos[here] if isinstance(cos, np.ndarray) else cos
                np.multiply(t, factor, out=t)  # ((2 * r1) * r2) * cosf: float32
                np.subtract(s, t, out=x)
                np.less_equal(x, self.squared_limit, out=h)
                np.greater_equal(x, 0.0, out=a)
                h &= a
                h[wrapped] = False
                count[into] += h
                if both:
                    count[there] += h
                    break


def _squared_limit(limit: np.float32) -> float:
    """The largest double x with float32(sqrt(x)) <= limit (sqrt and both roundings are monotonic)."""
    if np.isinf(limit):
        return math.inf

    def within(x: float) -> bool:
        with np.errstate(over="ignore"):
            return bool(np.float32(np.sqrt(np.float64(x))) <= limit)

    top = limit == np.finfo(np.float32).max
    gap = 2.0**104 if top else float(np.nextafter(limit, np.float32(np.inf))) - float(limit)
    middle = float(limit) + gap / 2  # halfway to the next float32: exact in double
    x = middle * middle
    while not within(x):
        x = math.nextafter(x, -math.inf)
    while within(math.nextafter(x, math.inf)):
        x = math.nextafter(x, math.inf)
    return x


def _distance_windows(ranges: np.ndarray, window: int, limit: np.float32) -> np.ndarray:
    """(n, beams - window + 1): the window starting at i has no NaN and every |r[i+k] - r[i]| <= limit."""
    starts = ranges.shape[1] - window + 1
    nan = np.isnan(ranges)
    first = ranges[:, :starts]
    invalid = nan[:, :starts].copy()
    for k in range(1, window):
        invalid |= nan[:, k : k + starts]
        invalid |= np.abs(ranges[:, k : k + starts] - first) > limit  # NaN (inf - inf) is not > limit
    return ~invalid


def _covered(valid: np.ndarray, window: int) -> np.ndarray:
    """(n, beams): beam j lies in a valid window, i.e. valid[i] for an i in [j - window + 1, j]."""
    n, starts = valid.shape
    padded = np.zeros((n, starts + window - 1), bool)
    padded[:, :starts] = valid
    return pairs.window_reduce(padded, window - 1, 0, np.logical_or, False)
