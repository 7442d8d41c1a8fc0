"""What the angular filters share: beam angles as the C++ accumulates them, and clearing beams in place."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from scanbatch.scan import ScanBatch

TWO_PI = 2.0 * math.pi  # M_PI * 2, as sector_filter.cpp writes it


class BeamAngles(NamedTuple):
    """Beam angles per distinct scan geometry; ``angles[rows[j], i]`` belongs to beam i of scan j."""

    angles: np.ndarray  # (geometries, beams + 1) float64
    rows: np.ndarray  # (n,) the geometry row of each scan
    first: np.ndarray  # (geometries,) one scan of each geometry


def beam_angles(batch: ScanBatch) -> BeamAngles:
    """The angle the C++ loop holds at each beam: a double started at angle_min, plus angle_increment per beam.

    ``np.add.accumulate`` adds in that same order (it never sums pairwise, unlike np.sum), so every angle
    is bit-identical to the C++. There are ``beams + 1`` columns: the last is the value after the final
    increment, which the copying bounds filter can report as angle_max. One row per distinct
    (angle_min, angle_increment) pair: scans of one recording share it, so the per-beam work is done once.
    """
    key = (batch.angle_min.view(np.uint32).astype(np.uint64) << np.uint64(32)) | batch.angle_increment.view(np.uint32)
    if len(key) and (key == key[0]).all():
        first = np.zeros(1, np.intp)
        rows = np.zeros(len(key), np.intp)
    else:
        _, first, rows = np.unique(key, return_index=True, return_inverse=True)
    steps = np.empty((len(first), batch.beams + 1), np.float64)
    steps[:, 0] = batch.angle_min[first]
    steps[:, 1:] = batch.angle_increment[first, None]
    return BeamAngles(np.add.accumulate(steps, axis=1), rows.reshape(-1), first)


def per_scan(values: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per-geometry rows spread to every scan; one shared row stays one row (numpy broadcasts it)."""
    return values if len(values) == 1 else values[rows]


def removal_value(batch: ScanBatch) -> np.ndarray:
    """``input_scan.range_max + 1.0``: computed in double, stored as float (one value per scan)."""
    return (batch.range_max.astype(np.float64) + 1.0).astype(np.float32)


def spans_of(row: np.ndarray, limit: int = 16) -> list[tuple[int, int]] | None:
    """The ``[a, b)`` column spans where a boolean row holds; None when there are more than ``limit``."""
    edges = np.flatnonzero(np.diff(row.astype(np.int8), prepend=np.int8(0), append=np.int8(0)))
    if len(edges) > 2 * limit:
        return None
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


Test = Callable[[np.ndarray], np.ndarray]
Value = np.ndarray | np.floating | float  # a range to write: one per scan, or one for all


def clear_beams(batch: ScanBatch, mask: np.ndarray, value: Value) -> ScanBatch:
    """Set ranges to ``value`` (per scan, or one number) and intensities to 0 where ``mask`` holds.

    ``mask`` is ``(n, beams)`` or ``(1, beams)`` (one row for every scan). As in the C++, only
    intensities that exist are zeroed: the first min(len(intensities), beams) of each scan.
    """
    if mask.shape[0] == 1 and (spans := spans_of(mask[0])) is not None:
        return clear_spans(batch, value, [(spans, None)])
    fill = _fill(value)
    ranges = np.where(mask, fill, batch.ranges)
    intensities = batch.intensities
    k = intensities.shape[1]
    if k:
        hit = mask[:, :k]
        if k > batch.beams:
            hit = np.pad(hit, ((0, 0), (0, k - batch.beams)))
        intensities = np.where(hit, np.float32(0.0), intensities)
    return batch.replace(ranges=ranges, intensities=intensities)


def clear_spans(batch: ScanBatch, value: Value, parts: list[tuple[list[tuple[int, int]], Test | None]]) -> ScanBatch:
    """``clear_beams`` for column spans shared by every scan: a copy, then writes into the spans only.

    Each part is ``(spans, test)``: every beam of the spans is cleared, or, with a test, those for which
    ``test(ranges of the span)`` holds. Spans of different parts must not overlap.
    """
    fill = _fill(value)
    ranges = batch.ranges.copy()
    k = batch.intensities.shape[1]
    intensities = batch.intensities.copy() if k else batch.intensities
    for spans, test in parts:
        for a, b in spans:
            given = batch.ranges[:, a:b]
            hit = None if test is None else test(given)
            ranges[:, a:b] = fill if hit is None else np.where(hit, fill, given)
            e = min(b, k)
            if e > a:
                intensities[:, a:e] = (
                    0.0 if hit is None else np.where(hit[:, : e - a], np.float32(0.0), intensities[:, a:e])
                )
    return batch.replace(ranges=ranges, intensities=intensities)


def _fill(value: Value) -> np.ndarray:
    value = np.asarray(value, np.float32)
    return value[:, None] if value.ndim else value
