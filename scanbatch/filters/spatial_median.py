"""LaserScanMedianSpatialFilter (ROS 2 laser_filters 2.0.8+): a median over neighbouring beams.

For each beam, the window is the beams within ``window_size // 2`` of it, cut at the scan's ends. The
window's values fall in four sets: finite, NaN, -inf, +inf. The largest set wins (ties: finite, then
NaN, then -inf, then +inf); if it is the finite one, the beam gets the upper median of the finite
values (``sorted[size / 2]``), otherwise NaN, -inf or +inf. Only ranges change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.kernels.wirth import order_statistic
from scanbatch.filters.params import REQUIRED, param
from scanbatch.flavour import Flavour
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class MedianSpatialParams:
    window_size: int = param(
        REQUIRED,
        "beams in the window, centred on each beam; an even size is made odd by adding 1 (as the C++ does)",
        minimum=1,
    )


class LaserScanMedianSpatialFilter(ScanFilter):
    """Replace each range by the median of the ranges around it (NaN/inf win where they are the majority)."""

    type_names = ("laser_filters/LaserScanMedianSpatialFilter",)
    Params = MedianSpatialParams
    differences = (
        "From ROS 2 laser_filters (2.0.8 and later; not in Noetic): available in both flavours with the same "
        "semantics, those of its newest version (majority vote between finite values, NaN, -inf and +inf). "
        "window_size is required: the C++ declares it with 0 when it is missing and then fails to configure. "
        "When more than 16 finite values hold both -0.0 and +0.0, the sign of a zero median follows a stable "
        "sort (libstdc++'s std::sort is stable only up to 16 elements)."
    )

    def __init__(self, params: MedianSpatialParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        size = params.window_size
        self.half = (size + 1 if size % 2 == 0 else size) // 2

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        n, beams = ranges.shape
        half = min(self.half, beams)  # a window wider than the scan is cut to the scan at both ends anyway
        if beams == 0 or half == 0:  # a window of one beam: every value wins its own vote
            return batch
        out = ranges.copy()
        slow = np.ones((n, beams), bool)  # beams whose window is not all finite, or is cut by the scan's ends
        inner = beams - 2 * half
        if inner > 0:
            # The common case: a whole window of finite values, whose plain median it is. A wide window over
            # wide scans goes a slice of beams at a time (the network keeps a scratch row per wire).
            median = np.empty((n, inner), ranges.dtype)
            step = max(1, _VOTE_VALUES // ((2 * half + 1) * n))
            for first in range(0, inner, step):
                last = min(first + step, inner)
                wires = [ranges[:, j + first : j + last] for j in range(2 * half + 1)]
                median[:, first:last] = order_statistic(wires, half)
            out[:, half : half + inner] = median
            other = ~np.isfinite(ranges)
            spoilt = other[:, :inner].copy()
            for j in range(1, 2 * half + 1):
                spoilt |= other[:, j : j + inner]
            slow[:, half : half + inner] = spoilt
            zero = median == 0  # -0.0 and +0.0 in one window: std::sort's order decides the sign
            if zero.any() and (np.signbit(ranges) & (ranges == 0)).any():
                slow[:, half : half + inner] |= zero
        rows, cols = np.nonzero(slow)
        step = max(1, _VOTE_VALUES // (2 * half + 1))  # each beam's window is gathered: a wide one, a few at a time
        for first in range(0, len(rows), step):
            part = slice(first, first + step)
            out[rows[part], cols[part]] = _window_vote(ranges, rows[part], cols[part], half)
        return batch.replace(ranges=out)


_VOTE_VALUES = 1 << 20  # window values gathered at once by the slow path (about 30 bytes each in temporaries)


def _window_vote(ranges: np.ndarray, rows: np.ndarray, cols: np.ndarray, half: int) -> np.ndarray:
    """The C++ result for the given beams, from their windows gathered as (m, window) arrays."""
    beams = ranges.shape[1]
    index = cols[:, None] + np.arange(-half, half + 1)
    inside = (index >= 0) & (index < beams)
    window = ranges[rows[:, None], np.clip(index, 0, beams - 1)]
    finite = inside & np.isfinite(window)
    n_finite = finite.sum(axis=1)
    n_nan = (inside & np.isnan(window)).sum(axis=1)
    n_neg = (inside & (window == -np.inf)).sum(axis=1)
    n_pos = (inside & (window == np.inf)).sum(axis=1)

    values = np.where(finite, window, np.float32(np.inf))
    rank = n_finite // 2
    lane = np.arange(len(rows))
    order = np.argsort(values, axis=1, kind="stable")  # std::sort is an insertion sort up to 16 values
    median = values[lane, order[lane, rank]]

    out = np.full(len(rows), np.inf, np.float32)
    out[(n_neg >= n_finite) & (n_neg >= n_nan) & (n_neg >= n_pos)] = -np.inf
    out[(n_nan >= n_finite) & (n_nan >= n_neg) & (n_nan >= n_pos)] = np.nan
    wins = (n_finite >= n_nan) & (n_finite >= n_neg) & (n_finite >= n_pos)
    out[wins] = median[wins]
    return out
