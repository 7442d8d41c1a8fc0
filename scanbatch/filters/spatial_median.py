"""LaserScanMedianSpatialFilter (ROS 2 laser_filters 2.0.8+): a median over neighbouring beams.

For each beam, the window is the beams within ``window_size // 2`` of it, cut at the scan's ends. The
window's values fall in four sets: finite, NaN, -inf, +inf. The largest set wins (ties: finite, then
NaN, then -inf, then +inf); if it is the finite one, the beam gets the upper median of the finite
values (``sorted[size / 2]``), otherwise NaN, -inf or +inf. Only ranges change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.chain.params import REQUIRED, param
from scanbatch.chain.registry import register
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.wirth import sort_wires
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class MedianSpatialParams:
    window_size: int = param(
        REQUIRED,
        "beams in the window, centred on each beam; an even size is made odd by adding 1 (as the C++ does)",
        minimum=1,
    )


@register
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

    def __init__(self, params: MedianSpatialParams, flavour: str) -> None:
        super().__init__(params, flavour)
        size = params.window_size
        self.half = (size + 1 if size % 2 == 0 else size) // 2

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        n, beams = ranges.shape
        half = self.half
        if beams == 0 or half == 0:
            return batch
        width = 2 * half + 1
        finite = np.isfinite(ranges)
        nan = np.isnan(ranges)
        counts = [_window_sum(m, half) for m in (finite, nan, ranges == -np.inf, ranges == np.inf)]
        n_finite, n_nan, n_neg, n_pos = counts

        padded = np.full((n, beams + 2 * half), np.inf, np.float32)  # outside the scan, or not finite: +inf
        padded[:, half : half + beams] = np.where(finite, ranges, np.float32(np.inf))
        ordered = sort_wires([padded[:, j : j + beams] for j in range(width)])
        rank = n_finite // 2
        median = (
            np.choose(rank, ordered)
            if width <= 32
            else np.take_along_axis(np.stack(ordered, axis=-1), rank[..., None], axis=-1)[..., 0]
        )
        _fix_zero_signs(median, padded, rank, width, beams)

        out = np.full_like(ranges, np.inf)
        out = np.where((n_neg >= n_finite) & (n_neg >= n_nan) & (n_neg >= n_pos), np.float32(-np.inf), out)
        out = np.where((n_nan >= n_finite) & (n_nan >= n_neg) & (n_nan >= n_pos), np.float32(np.nan), out)
        out = np.where((n_finite >= n_nan) & (n_finite >= n_neg) & (n_finite >= n_pos), median, out)
        return batch.replace(ranges=out.astype(np.float32, copy=False))


def _window_sum(mask: np.ndarray, half: int) -> np.ndarray:
    """For each beam, how many beams within ``half`` of it (inside the scan) are set in ``mask``."""
    n, beams = mask.shape
    total = np.zeros((n, beams + 1), np.int32)
    np.cumsum(mask, axis=1, out=total[:, 1:])
    hi = np.minimum(np.arange(beams) + half + 1, beams)
    lo = np.maximum(np.arange(beams) - half, 0)
    return total[:, hi] - total[:, lo]


def _fix_zero_signs(median: np.ndarray, padded: np.ndarray, rank: np.ndarray, width: int, beams: int) -> None:
    """Where a zero median's window holds -0.0 and +0.0, take the zero std::sort puts at that rank.

    std::sort on up to 16 values is an insertion sort, which keeps equal values in their order, so the
    rank-th value is the (rank - values below zero)-th zero of the window, in beam order.
    """
    lanes = np.flatnonzero(median == 0)
    if not len(lanes) or not (np.signbit(padded) & (padded == 0)).any():
        return
    row, beam = np.divmod(lanes, beams)
    window = padded[row[:, None], beam[:, None] + np.arange(width)]
    zero = window == 0
    signs = np.signbit(window) & zero
    mixed = signs.any(axis=1) & (zero & ~signs).any(axis=1)
    if not mixed.any():
        return
    window, zero, lanes = window[mixed], zero[mixed], lanes[mixed]
    wanted = rank.reshape(-1)[lanes] - (window < 0).sum(axis=1)
    ordinal = np.cumsum(zero, axis=1) - 1
    pick = np.argmax(zero & (ordinal == wanted[:, None]), axis=1)
    median.reshape(-1)[lanes] = window[np.arange(len(lanes)), pick]
