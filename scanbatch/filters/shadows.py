"""ScanShadowsFilter: remove the veiling points ("shadows", mixed pixels) seen at grazing depth edges."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.filters.base import MAX_BEAMS, FilterContext, ScanFilter
from scanbatch.filters.kernels import libm, pairs
from scanbatch.filters.params import REQUIRED, param
from scanbatch.flavour import ROS1, Flavour
from scanbatch.scan import ScanBatch

_PAIRWISE_NEIGHBORS = 6  # up to this many neighbours, pair by pair; beyond, one sliding minimum


@dataclass(frozen=True, kw_only=True)
class ShadowsParams:
    min_angle: float = param(
        REQUIRED,
        "degrees: a beam is a shadow start when the line from its point to a neighbour's meets its ray at less than "
        "this (0: never)",
        minimum=0.0,
        maximum=90.0,
        clamp="the C++ clamps min_angle into [0, 90]",
    )
    max_angle: float = param(
        REQUIRED,
        "degrees: ... or at more than this (180: almost never)",
        minimum=90.0,
        maximum=180.0,
        clamp="the C++ clamps max_angle into [90, 180]",
    )
    window: int = param(
        REQUIRED,
        "neighbours either side that each beam is compared with",
        minimum=0,
        clamp="with a negative window the C++ compares no neighbours, as with 0",
    )
    neighbors: int = param(
        0,
        "beams either side of a shadow start that become NaN when farther than it (Noetic's .cfg says 20, but "
        "configure() makes the default 0)",
        minimum=0,
        clamp="with negative neighbors the C++ removes no neighbour, as with 0",
    )
    remove_shadow_start_point: bool = param(False, "remove the shadow start point itself as well")


class ScanShadowsFilter(ScanFilter):
    """Set to NaN the beams behind a shadow start point: a point that sees a neighbour at a grazing angle.

    Beam i is a shadow start when, for some neighbour j = i + y (0 < |y| <= window), the float32 tangent
    ``|r_j sin(y inc)| / (r_i - r_j cos(y inc))`` is in (0, tan min_angle) or is <= 0 and above
    ``-|tan max_angle|`` (tangents by C ``tanf`` of the float32 angle, as the C++ does). Every beam
    within ``neighbors`` of a start that is strictly farther than it becomes NaN (and the start itself
    with remove_shadow_start_point). NaN ranges are never starts and never farther.
    """

    type_names = ("laser_filters/ScanShadowsFilter",)
    Params = ShadowsParams
    reconfigurable = ("min_angle", "max_angle", "window", "neighbors", "remove_shadow_start_point")  # its .cfg
    differences = (
        "min_angle outside 0..90 and max_angle outside 90..180 are clamped into them with a warning, as the C++ "
        'clamps them (its configure() logs "Forcing min_angle = 0"); --strict refuses them, and a NaN angle is '
        "refused. A negative window or neighbors is taken as 0 with a warning (the C++ then compares or removes "
        "nothing, as with 0). window, neighbors and the bool must have their YAML types: `window: 1.0` fails "
        "configure in the C++ too, while a bool given as 1 (or neighbors as 2.0) is silently ignored by Noetic and "
        "refused here. Noetic takes sin/cos from a table built by float32 "
        "accumulation (a = -window*inc; a += inc); ROS 2 computes sinf/cosf(y*inc) per pair: the two can differ by "
        "one ulp for window >= 3, and each flavour reproduces its own. remove_shadow_start_point exists in ROS 2 "
        "since 2.0.9. Noetic reads an empty table (crash) when the first scan's angle_increment is 0; scanbatch uses "
        "sin 0 = 0, cos 0 = 1 there, as ROS 2 does."
    )

    def __init__(self, params: ShadowsParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        if params.window > MAX_BEAMS:  # Noetic's angle tables grow with the window, scan or no scan
            raise ValueError(f"window {params.window} is more than {MAX_BEAMS} beams either side, wider than any scan")
        self.reconfigured(frozenset())

    def reconfigured(self, names: frozenset[str]) -> None:
        """The detector's tangents from the angles, and sin/cos tables for the window (built on the next scan).

        The reconfigure callback does this too, without configure()'s clamp of the angles into [0, 90] and
        [90, 180]: a run-time min_angle of 120 (the .cfg allows 0..360) is taken as it is.
        """
        p = self.params
        # ScanShadowDetector::configure: tanf of the float angles, signs forced (min >= 0, max <= 0).
        self.min_tan = abs(libm.tanf(np.float32(p.min_angle * math.pi / 180.0)))
        self.max_tan = -abs(libm.tanf(np.float32(p.max_angle * math.pi / 180.0)))
        self._tables = libm.IncrementTables()

    def refuse(self, name: str, value: Any) -> str | None:
        if name in ("window", "neighbors") and not 0 <= value <= MAX_BEAMS:
            return f"{name} {value} is outside 0..{MAX_BEAMS}"
        return None

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        ranges = batch.ranges
        n, beams = ranges.shape
        if self.params.window == 0 or beams < 2 or n == 0:
            return batch
        span = min(self.params.window, beams - 1)  # offsets past the scan's ends pair with nothing
        sines, cosines = self._geometry(batch.angle_increment, span)
        flat = ranges.reshape(-1)
        start = np.zeros(n * beams, bool)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for rows in pairs.blocks(n, beams):
                part = slice(rows.start * beams, rows.stop * beams)
                tables = (sines, cosines) if len(sines) == 1 else (sines[rows], cosines[rows])
                self._starts(flat[part], *tables, beams, start[part])
        return self._remove(batch, start.reshape(n, beams))

    def _starts(self, r: np.ndarray, sines: np.ndarray, cosines: np.ndarray, beams: int, out: np.ndarray) -> None:
        """OR into ``out`` the shadow starts of a flat block of whole scans (tables over offsets -w..w)."""
        w = sines.shape[1] // 2
        size = r.size
        magnitude = np.abs(r)  # |r2 * sin| == |r2| * |sin|
        perpendicular, tangent = np.empty(size, np.float32), np.empty(size, np.float32)
        hit, above = np.empty(size, bool), np.empty(size, bool)
        for y in range(-w, w + 1):
            if y == 0:
                continue
            here, there = pairs.pair(y, size)
            s = pairs.per_beam(sines, y + w, beams)  # a scalar, or one value per beam (scans differ)
            c = pairs.per_beam(cosines, y + w, beams)
            s = s[here] if isinstance(s, np.ndarray) else s
            c = c[here] if isinstance(c, np.ndarray) else c
            length = size - abs(y)
            x, t, h, a = perpendicular[:length], tangent[:length], hit[:length], above[:length]
            np.multiply(r[there], c, out=x)
            np.subtract(r[here], x, out=x)  # r1 - r2 * cos
            np.multiply(magnitude[there], s, out=t)
            np.divide(t, x, out=t)  # |r2 * sin| / (r1 - r2 * cos)
            self._is_shadow(t, h, a)
            h[pairs.wrapped(y, size // beams, beams)] = False
            out[here] |= h

    def _is_shadow(self, tangent: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
        """ScanShadowDetector::isShadow: t > 0 ? t < min_tan : t > max_tan (NaN never), with max_tan < 0 <= min_tan."""
        if self.min_tan > 0:
            np.less(tangent, self.min_tan, out=out)
        else:
            np.less_equal(tangent, 0, out=out)
        np.greater(tangent, self.max_tan, out=work)
        out &= work

    def _geometry(self, increment: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
        """|sin| and cos of the angle of offset y = -span..span: a (1, 2 span + 1) table, or (n, ...) if scans differ.

        Kept per increment. Noetic (prepareForInput) accumulates in float32 from -window * increment (the
        whole window, so the angles of the offsets used are those sums); ROS 2 uses y * increment.
        """
        table, inverse = self._tables.lookup(increment, lambda inc: self._sin_cos(inc, span), tag=span)
        sines, cosines = table[:, 0], table[:, 1]
        return (sines, cosines) if len(table) == 1 else (sines[inverse], cosines[inverse])

    def _sin_cos(self, increments: np.ndarray, span: int) -> np.ndarray:
        """(d, 2, 2 span + 1): |sinf| and cosf of each offset's angle, for each of d increments."""
        w = self.params.window
        if self.flavour == ROS1:  # included_angle = -window * inc, then += inc once per offset, in float
            width = w + span + 1  # the angle of offset span is the sum after w + span additions
            angles = np.empty((len(increments), 2 * span + 1), np.float32)
            for rows in pairs.blocks(len(increments), width, 1 << 22):  # a huge window: a few MB at a time
                steps = np.repeat(increments[rows, None], width, axis=1)
                steps[:, 0] = np.float32(-w) * increments[rows]
                angles[rows] = np.add.accumulate(steps, axis=1)[:, w - span :]  # sequential float32 sums
        else:
            angles = np.arange(-span, span + 1, dtype=np.float32)[None, :] * increments[:, None]
        return np.stack([np.abs(libm.sinf(angles)), libm.cosf(angles)], axis=1)

    def _remove(self, batch: ScanBatch, start: np.ndarray) -> ScanBatch:
        """NaN every beam within ``neighbors`` of a shadow start and farther than it (the start too, if asked)."""
        starts = start.reshape(-1)
        if not starts.any():
            return batch
        n, beams = batch.ranges.shape
        r = batch.ranges.reshape(-1)
        k = min(self.params.neighbors, beams)  # neighbours past the scan's ends are none
        if k <= _PAIRWISE_NEIGHBORS:
            remove = starts.copy() if self.params.remove_shadow_start_point else np.zeros(r.size, bool)
            for y in range(-k, k + 1):  # start i, neighbour j = i + y: removed when r[i] < r[j]
                if y == 0 or abs(y) >= beams:
                    continue
                here, there = pairs.pair(y, r.size)
                farther = np.less(r[here], r[there])
                farther &= starts[here]
                farther[pairs.wrapped(y, n, beams)] = False
                remove[there] |= farther
        else:  # farther than some start within k beams == farther than the nearest of them (never NaN)
            nearest = pairs.window_reduce(np.where(start, batch.ranges, np.float32(np.inf)), k, k, np.minimum, np.inf)
            remove = (batch.ranges > nearest).reshape(-1)
            if self.params.remove_shadow_start_point:
                remove |= starts
        out = batch.ranges.copy()
        out.reshape(-1)[np.flatnonzero(remove)] = np.nan
        return batch.replace(ranges=out)
