"""LaserScanBinningFilter (ROS 2 laser_filters 2.0.10 / 2.3.1 and later): a fixed number of beams per scan.

The output has ``num_bins`` beams spread over the input's arc: ``angle_increment = (angle_max -
angle_min) / num_bins`` and ``angle_max = angle_min + num_bins * angle_increment`` (float arithmetic).
Input beam i goes to bin ``floor(i * angle_increment_in / angle_increment_out)``; where several land in
one bin the last wins, and a bin nothing lands in is NaN (range and intensity). Every other field is
copied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbatch.filters.base import MAX_BEAMS, FilterContext, ScanFilter
from scanbatch.filters.params import REQUIRED, param
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class BinningParams:
    num_bins: int = param(REQUIRED, "beams in every output scan (at most 2^20)", minimum=1, maximum=MAX_BEAMS)


class LaserScanBinningFilter(ScanFilter):
    """Resample each scan onto num_bins evenly spaced beams over its arc (last reading per bin; empty bins NaN)."""

    type_names = ("laser_filters/LaserScanBinningFilter",)
    Params = BinningParams
    differences = (
        "From ROS 2 laser_filters (jazzy 2.0.10, rolling 2.3.1; not in Noetic): available in both flavours with "
        "the same semantics. num_bins is required and must be >= 1: the C++ means to default to 359, but ROS 2's "
        "getParam declares a missing num_bins as 0, and 0 bins (or a negative value, which keeps 359) make it "
        "write past its arrays. Where the C++ reads or writes out of bounds, scanbatch does the sane thing: a "
        "beam whose bin index is negative, NaN or >= num_bins (typically the last beam, exactly at angle_max) is "
        "dropped, and bins of beams that have no intensity (short or empty intensities) keep a NaN intensity."
    )

    def output_beams(self, beams: int) -> int:
        return self.params.num_bins

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        bins = self.params.num_bins
        n, beams = batch.ranges.shape
        increment = (batch.angle_max - batch.angle_min) / np.float32(bins)  # float32, as the C++
        angle_max = batch.angle_min + np.float32(bins) * increment
        ranges = np.full((n, bins), np.nan, np.float32)
        intensities = np.full((n, bins), np.nan, np.float32)
        n_intensities = batch.intensities.shape[1]
        # The bins depend on (angle_increment, new increment) only: scans of one geometry share them.
        key = batch.angle_increment.view(np.uint32).astype(np.uint64) << np.uint64(32)
        key |= increment.view(np.uint32)
        geometries, group = np.unique(key, return_inverse=True)
        if len(geometries) <= _GROUPS:
            for g in range(len(geometries)):
                rows = np.flatnonzero(group == g)
                _, source, target = _bin_map(batch.angle_increment[rows[:1]], increment[rows[:1]], beams, bins)
                sel = slice(None) if len(rows) == n else rows
                ranges[sel, target] = batch.ranges[sel][:, source]
                has = source < n_intensities
                intensities[sel, target[has]] = batch.intensities[sel][:, source[has]]
        else:
            rows, source, target = _bin_map(batch.angle_increment, increment, beams, bins)
            ranges[rows, target] = batch.ranges[rows, source]
            has = source < n_intensities
            intensities[rows[has], target[has]] = batch.intensities[rows[has], source[has]]
        return batch.replace(ranges=ranges, intensities=intensities, angle_increment=increment, angle_max=angle_max)


_GROUPS = 16  # up to this many scan geometries in a batch are binned one geometry at a time


def _bin_map(
    increment_in: np.ndarray, increment_out: np.ndarray, beams: int, bins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scan, beam, bin) of every beam that ends up in a bin (the last one of its scan to land there)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        position = np.arange(beams, dtype=np.float32) * increment_in[:, None] / increment_out[:, None]
        index = np.floor(position)
    valid = (index >= 0) & (index < bins)  # False for NaN
    index = np.where(valid, index, -1).astype(np.int64)
    # The last beam landing in a bin wins: keep a beam unless a later beam of its scan has its bin.
    prefix = bool(np.all(valid[:, 1:] <= valid[:, :-1]))  # the usual case: only trailing beams fall out
    if prefix and np.all((np.diff(index, axis=1) >= 0) | ~valid[:, 1:]):
        later = np.zeros(index.shape, bool)
        later[:, :-1] = index[:, :-1] == index[:, 1:]  # -1 never equals a bin
    else:
        later = _shadowed(index, bins)
    rows, sources = np.nonzero(valid & ~later)
    return rows, sources, index[rows, sources]


def _shadowed(index: np.ndarray, bins: int) -> np.ndarray:
    """True where a later beam of the same scan has the same bin (index -1: no bin)."""
    n, beams = index.shape
    flat = (np.arange(n)[:, None] * (bins + 1) + index + 1).reshape(-1)  # distinct per scan and bin
    order = np.argsort(flat, kind="stable")
    sorted_flat = flat[order]
    shadow = np.zeros(n * beams, bool)
    shadow[order[:-1]] = sorted_flat[:-1] == sorted_flat[1:]
    return shadow.reshape(n, beams)
