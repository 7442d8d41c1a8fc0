"""LaserScanAngularBoundsFilter (cut the scan to an angular span) and its in-place variant (blank a span)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.kernels.angular import TWO_PI, beam_angles, clear_beams, per_scan, removal_value
from scanbatch.filters.kernels.stamps import shift_stamps
from scanbatch.filters.params import REQUIRED, param
from scanbatch.flavour import ROS1, ROS2
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class AngularBoundsParams:
    lower_angle: float = param(REQUIRED, "keep beams from the first whose angle is >= this (radians)")
    upper_angle: float = param(REQUIRED, "stop after the last beam whose next angle would pass this (radians)")


class LaserScanAngularBoundsFilter(ScanFilter):
    """Cut each scan to the beams between lower_angle and upper_angle (fewer beams, new angle_min/angle_max).

    The C++ walks the beams with a double angle: it skips beams while ``angle < lower_angle`` (moving
    the stamp by time_increment for each), keeps beams until ``angle + angle_increment > upper_angle``,
    and reports the angle it stopped at as angle_max (after the last beam, one increment past it). Noetic
    has a mirrored branch for angle_increment <= 0 (skip while ``angle > upper_angle``, stop when the next
    angle is ``< lower_angle``); ROS 2 has not, and a ROS 2 chain runs the counter-clockwise rule always.

    Scans of one batch can keep different beam counts (angle_min differs). update() then returns a list of
    batches, one per run of consecutive scans with the same count, in order; the chain carries each run
    through the later filters in order (see FilterChain.runs).
    """

    type_names = ("laser_filters/LaserScanAngularBoundsFilter",)
    Params = AngularBoundsParams
    differences = (
        "ROS 2 has no clockwise branch: a ROS 2 chain treats angle_increment < 0 with the counter-clockwise rule "
        "(it usually keeps one beam), as the ros2 code does. The stamp moves by time_increment per skipped beam "
        "with ros::Duration rounding to the nanosecond (Noetic) or rclcpp::Duration truncating (ROS 2). Where "
        "intensities are shorter than the kept beams, the C++ leaves stale values of its reused output buffer "
        "in the output; scanbatch writes 0 there (what the C++ gives on a fresh buffer) and keeps the C++ "
        "lengths. A scan whose moved stamp is out of range or whose time_increment is not finite (the C++ "
        "throws) gets no output. Several intervals are not supported here (a cut scan is one span): chain this "
        "filter for the outer span and LaserScanAngularBoundsFilterInPlace with intervals for the gaps."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch | list[ScanBatch]:
        p = self.params
        angles, rows, first = beam_angles(batch)
        n = batch.beams
        here, after = angles[:, :n], angles[:, 1:]
        clockwise = ~(batch.angle_increment[first] > 0) & (self.flavour == ROS1)  # NaN takes the else branch too
        skip, stop = here < p.lower_angle, after > p.upper_angle
        if clockwise.any():  # Noetic's mirrored branch, for the geometries that turn clockwise
            cw = clockwise[:, None]
            skip = np.where(cw, here > p.upper_angle, skip)
            stop = np.where(cw, after < p.lower_angle, stop)
        start = _first_true(~skip)  # n: every beam skipped
        stop &= np.arange(n) >= start[:, None]
        last = _first_true(stop)  # n: no stop, the loop ran to the end
        count = np.minimum(last, n - 1) - start + 1
        geometry = np.arange(len(angles))
        angle_min = angles[geometry, start].astype(np.float32)
        angle_max = angles[geometry, last].astype(np.float32)  # the angle after the last beam if no stop

        start, count = start[rows], count[rows]
        sec, nsec, bad = shift_stamps(batch.stamp_sec, batch.stamp_nsec, start, batch.time_increment, self.flavour)
        out = batch.replace(angle_min=angle_min[rows], angle_max=angle_max[rows], stamp_sec=sec, stamp_nsec=nsec)
        if bad.any():
            out = out.failed(bad)
        ranges, intensities, lengths = _cut(out, start, count)
        cuts = (np.flatnonzero(np.diff(count)) + 1).tolist()
        if not cuts:
            return out.replace(ranges=ranges, intensities=intensities)
        return [  # a run of scans with one beam count each: scans a..b with their cut arrays
            out.select(slice(a, b)).replace(
                ranges=np.ascontiguousarray(ranges[a:b, : count[a]]),
                intensities=np.ascontiguousarray(intensities[a:b, : lengths[a]]),
            )
            for a, b in zip([0, *cuts], [*cuts, len(batch)])
        ]


def _first_true(mask: np.ndarray) -> np.ndarray:
    """Per row, the index of the first True, or the row length when there is none."""
    if not mask.shape[1]:
        return np.zeros(len(mask), np.intp)
    return np.where(mask.any(axis=1), np.argmax(mask, axis=1), mask.shape[1])


def _cut(batch: ScanBatch, start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ranges and intensities of every scan cut to its ``count`` beams from ``start``, padded to the widest.

    Intensities follow the C++: ``count`` of them when the input has at least that many, else as many as
    the input has (``lengths``); entry p comes from input beam start + p when that exists, and is 0 otherwise
    (the C++ leaves whatever its reused output buffer held there).
    """
    beams, k = batch.beams, batch.intensities.shape[1]
    lengths = np.where(k >= count, count, k)
    width, length = int(count.max(initial=0)), int(lengths.max(initial=0))
    same = bool(len(start)) and bool((start == start[0]).all())
    s = int(start[0]) if same else 0
    if same:  # one cut for every scan (a recording's usual case): slices, no gather
        ranges = batch.ranges[:, s : s + width]
    else:
        ranges = np.take_along_axis(batch.ranges, np.minimum(start[:, None] + np.arange(width), beams - 1), axis=1)
    source = start[:, None] + np.arange(length)
    if same and s + length <= k:
        intensities = batch.intensities[:, s : s + length]
    elif k:
        picked = np.take_along_axis(batch.intensities, np.minimum(source, k - 1), axis=1)
        intensities = np.where(source < k, picked, np.float32(0.0))
    else:
        intensities = np.zeros(source.shape, np.float32)
    return np.ascontiguousarray(ranges), np.ascontiguousarray(intensities, np.float32), lengths


def _intervals(value: Any) -> tuple[tuple[float, float], ...]:
    """``intervals``: a list of [lower, upper] pairs of numbers."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"must be a list of [lower, upper] pairs, not {value!r}")
    pairs = []
    for pair in value:
        if (
            not isinstance(pair, list)
            or len(pair) != 2
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in pair)
        ):
            raise ValueError(f"must be a list of [lower, upper] pairs of numbers; {pair!r} is not one")
        pairs.append((float(pair[0]), float(pair[1])))
    return tuple(pairs)


@dataclass(frozen=True, kw_only=True)
class AngularBoundsInPlaceParams:
    lower_angle: float | None = param(
        None, "blank beams whose angle is > this and < upper_angle (radians; required unless intervals is given)"
    )
    upper_angle: float | None = param(None, "see lower_angle (radians; required unless intervals is given)")
    intervals: tuple[tuple[float, float], ...] | None = param(
        None,
        "scanbatch extension: several [lower, upper] spans to blank, instead of lower/upper_angle",
        convert=_intervals,
    )
    wrap_angles: bool = param(
        False,
        "scanbatch extension: read spans on the circle (lower > upper runs through pi; angles match modulo 2 pi)",
    )
    replace_with_nan: bool = param(False, "write NaN instead of range_max + 1 (ROS 2 2.0.8+)", flavours=(ROS2,))
    replacement_value: float | None = param(
        None, "scanbatch extension: the range to write (default: range_max + 1, as the C++)"
    )

    def __post_init__(self) -> None:
        if self.intervals is None:
            for name in ("lower_angle", "upper_angle"):
                if getattr(self, name) is None:
                    raise ValueError(f"needs parameter {name!r} (or intervals)")
        elif self.lower_angle is not None or self.upper_angle is not None:
            raise ValueError("takes either lower_angle and upper_angle or intervals, not both")
        if self.replace_with_nan and self.replacement_value is not None:
            raise ValueError("takes either replace_with_nan or replacement_value, not both")


class LaserScanAngularBoundsFilterInPlace(ScanFilter):
    """Blank the beams with lower_angle < angle < upper_angle: range -> range_max + 1, intensity -> 0.

    Angles are the C++ double accumulation from angle_min; the comparisons are strict, and with
    lower_angle >= upper_angle nothing is blanked (unless wrap_angles).
    """

    type_names = ("laser_filters/LaserScanAngularBoundsFilterInPlace",)
    Params = AngularBoundsInPlaceParams
    differences = (
        "replace_with_nan (ROS 2 2.0.8+, default false; only the range changes, the intensity still becomes 0) "
        "exists only in a ROS 2 chain. scanbatch extensions, off by default: intervals (several spans in one "
        "filter), replacement_value (any range to write; intensities still become 0), wrap_angles (a span with "
        "lower > upper runs through pi, e.g. 3.0..-3.0, and every span also matches beam angles shifted by "
        "multiples of 2 pi; without it, lower > upper blanks nothing, as in laser_filters)."
    )

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        p = self.params
        angles, rows, _ = beam_angles(batch)
        here = angles[:, : batch.beams]
        spans = p.intervals if p.intervals is not None else ((p.lower_angle, p.upper_angle),)
        mask = np.zeros(here.shape, bool)
        for lower, upper in spans:
            mask |= _span(here, lower, upper, p.wrap_angles)
        if p.replacement_value is not None:
            value: np.ndarray | np.floating = np.float32(p.replacement_value)
        elif p.replace_with_nan:
            value = np.float32(math.nan)
        else:
            value = removal_value(batch)
        return clear_beams(batch, per_scan(mask, rows), value)


def _span(angles: np.ndarray, lower: float, upper: float, wrap: bool) -> np.ndarray:
    """``lower < angle < upper`` as the C++ tests it; with ``wrap``, also the same span on the circle.

    On the circle the span runs counter-clockwise from lower for ``upper - lower`` (plus 2 pi when
    negative); an angle is in it when ``(angle - lower) mod 2 pi`` is strictly inside that width. A width
    of 2 pi or more is the whole circle. Inside [lower, lower + 2 pi) this adds nothing to the C++ test.
    """
    inside = (angles > lower) & (angles < upper)
    if not wrap:
        return inside
    width = upper - lower
    if width < 0:
        width += TWO_PI
    if width >= TWO_PI:
        return inside | np.isfinite(angles)
    if not width > 0:  # zero or NaN
        return inside
    with np.errstate(invalid="ignore"):
        offset = np.mod(angles - lower, TWO_PI)
    return inside | ((offset > 0) & (offset < width))
