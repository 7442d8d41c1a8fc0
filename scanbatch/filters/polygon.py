"""LaserScanPolygonFilter and StaticLaserScanPolygonFilter: remove the beams inside a 2-D polygon."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.kernels.frame_aware import (
    ONE_BEAM_NOTE,
    STAMP_ZERO_NOTE,
    apply_hits,
    as_of,
    buffer_of,
    note_failures,
)
from scanbatch.filters.params import param
from scanbatch.flavour import Flavour
from scanbatch.scan import ScanBatch

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def parse_polygon(value: Any) -> tuple[tuple[float, float], ...]:
    """A ``convert`` for ``polygon``: ``[[x1, y1], ...]`` as a YAML list or as a string, 0 or >= 3 points.

    As in laser_filters, a YAML list is written out with ``std::to_string`` (6 decimals) and read back
    as float, so every vertex is rounded to 1e-6; the string form is read as float directly.
    """
    if isinstance(value, str):
        points = _parse_string(value)
    elif isinstance(value, list):
        points = []
        for point in value:
            if not isinstance(point, list) or len(point) != 2:
                raise ValueError(f"must be a list of [x, y] pairs, but has {point!r}")
            for v in point:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ValueError(f"must hold finite numbers, not {v!r}")
            x, y = (float(np.float32(f"{float(np.float32(v)):f}")) for v in point)
            points.append((x, y))
    else:
        raise ValueError(f"must be a list [[x1, y1], [x2, y2], ...] or such a string, not {value!r}")
    if 0 < len(points) < 3:
        raise ValueError(
            f"has {len(points)} point(s); a polygon needs at least 3 (laser_filters throws from configure())"
        )
    return tuple(points)


def _parse_string(text: str) -> list[tuple[float, float]]:
    """The ``[[x, y], ...]`` string form (the one dynamic_reconfigure and ROS 2 parameters carry)."""
    rest = text.strip()
    if not (rest.startswith("[") and rest.endswith("]")):
        raise ValueError(f"must look like [[x1, y1], [x2, y2], ...], not {text!r}")
    inner = rest[1:-1].strip()
    points: list[tuple[float, float]] = []
    for group in re.findall(r"\[([^\[\]]*)\]", inner):
        numbers = [g.strip() for g in group.replace(",", " ").split()]
        if len(numbers) != 2 or not all(_NUMBER.fullmatch(n) for n in numbers):
            raise ValueError(f"must hold pairs of numbers, not [{group}]")
        x, y = (float(np.float32(float(n))) for n in numbers)
        pair = (x, y)
        if not all(math.isfinite(v) for v in pair):
            raise ValueError(f"must hold finite numbers, not [{group}]")
        points.append(pair)
    if re.sub(r"\[[^\[\]]*\]", "", inner).replace(",", "").strip():
        raise ValueError(f"must look like [[x1, y1], [x2, y2], ...], not {text!r}")
    return points


def padded(polygon: tuple[tuple[float, float], ...], padding: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices as float32 x and y arrays, each moved by ``sign(v) * padding`` (0 stays 0), as padPolygon."""
    xy = np.array(polygon, dtype=np.float32).reshape(-1, 2).astype(np.float64)
    moved = (xy + np.sign(xy) * padding).astype(np.float32)
    return moved[:, 0].copy(), moved[:, 1].copy()


def in_polygon(px: np.ndarray, py: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """laser_filters' crossing test (W. R. Franklin's) of float32 points against float32 vertices.

    Vertex differences are float32 (the C++ subtracts two floats), the rest double, as in the C++.
    The crossing abscissa is computed only for the points whose y lies across the edge.
    """
    inside = np.zeros(px.size, bool)
    if len(vx) == 0:
        return inside.reshape(px.shape)
    flat_x, flat_y = px.reshape(-1), py.reshape(-1)
    above = [flat_y < v for v in vy]  # vertex y > point y (float32 both, as the double comparison)
    for i in range(len(vx)):
        j = i - 1 if i else len(vx) - 1
        across = np.flatnonzero(above[i] != above[j])
        if not len(across):
            continue
        dx = np.float64(vx[j] - vx[i])
        dy = np.float64(vy[j] - vy[i])
        edge_x = dx * (flat_y[across].astype(np.float64) - np.float64(vy[i])) / dy + np.float64(vx[i])
        hit = across[flat_x[across].astype(np.float64) < edge_x]
        inside[hit] = ~inside[hit]
    return inside.reshape(px.shape)


@dataclass(frozen=True, kw_only=True)
class PolygonParams:
    polygon: tuple = param(
        doc="[[x1, y1], [x2, y2], ...] (YAML list or string; 0 or at least 3 points)", convert=parse_polygon
    )
    polygon_frame: str = param(doc="frame of the polygon")
    invert: bool = param(False, "remove the beams outside the polygon instead")
    polygon_padding: float = param(0.0, "move each vertex away from the axes by this much (sign(v) * padding)")


@dataclass(frozen=True, kw_only=True)
class StaticPolygonParams(PolygonParams):
    transform_timeout: float = param(5.0, "seconds the C++ waits for the transform; accepted, the pipeline waits")


_POLYGON_DIFFERENCES = (
    "The polygon is accepted as a YAML list (rounded to 6 decimals through std::to_string, as the C++ does) or "
    "as the string form '[[x, y], ...]' (read as float, no rounding; Noetic's configure() only takes the list). "
    "A polygon of 1 or 2 points (the C++ throws from configure(), crashing the node), a missing polygon or "
    "polygon_frame, and non-finite vertices are refused (exit 2). Not in laser_filters' ros2 branch: a ROS 2 "
    "chain gets the Noetic behaviour. "
)


class LaserScanPolygonFilter(ScanFilter):
    """Set the range to NaN where the beam's point in polygon_frame lies inside the polygon (x, y only).

    Beams laser_geometry does not project (NaN, +-inf, r >= range_max, r < range_min) are never
    touched. The scan fails (no output) when a transform is missing (waitForTransform time, start, end).
    The beam of a 1-beam scan projects to NaN (laser_geometry), which is never inside the polygon.
    """

    type_names = ("laser_filters/LaserScanPolygonFilter",)
    Params = PolygonParams
    differences = _POLYGON_DIFFERENCES + (
        "Transforms come from the recording's /tf and /tf_static (waiting up to 1 s of log time, like the C++ "
        "waitForTransform). "
        + ONE_BEAM_NOTE
        + STAMP_ZERO_NOTE
        + "laser_geometry caches its cos/sin table on (beams, angle_min, angle_max) only; scanbatch computes it from "
        "angle_increment too."
    )

    def __init__(self, params: PolygonParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        self.vx, self.vy = padded(params.polygon, params.polygon_padding)

    def tf_frames(self) -> tuple[str, ...]:
        return (self.params.polygon_frame,)

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        from scanbatch.tf.project import project  # scipy loads when a frame-aware filter runs

        buffer = buffer_of(context)
        frame = self.params.polygon_frame
        points = project(batch, frame, buffer, self.flavour, wait=True, need_z=False, as_of=as_of(context, batch))
        note_failures(buffer, "LaserScanPolygonFilter", points)
        inside = in_polygon(points.x, points.y, self.vx, self.vy)
        hit = points.valid & (~inside if self.params.invert else inside)
        return apply_hits(batch, hit, points.ok)


class StaticLaserScanPolygonFilter(ScanFilter):
    """Set the range to NaN where the beam lies inside the polygon, moved once into the laser frame.

    The polygon is transformed (x, y; z taken as 0 and dropped) into the scan's frame once, with the
    transform at the first scan's stamp; then every beam's float (x, y) is tested as is: range_min and
    range_max are ignored, NaN/inf ranges are never inside (with invert they become NaN).
    """

    type_names = ("laser_filters/StaticLaserScanPolygonFilter",)
    Params = StaticPolygonParams
    differences = _POLYGON_DIFFERENCES + (
        "The C++ transforms the polygon with the newest transform a fresh tf listener holds when the first scan "
        "arrives; scanbatch uses the transform at the first scan's stamp (the same for the static transforms the "
        "filter is meant for; the latest, tf2's time 0, for a scan stamped 0), and keeps one transformed polygon "
        "per scan frame_id (the C++ keeps the first frame's for every later scan). transform_timeout is accepted; "
        "the pipeline waits for transforms itself. "
        "The C++ caches cos/sin on (beams, angle_min, angle_max) only; scanbatch computes them from "
        "angle_increment too."
    )

    def __init__(self, params: StaticPolygonParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        self.vx, self.vy = padded(params.polygon, params.polygon_padding)
        self.in_frame: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # scan frame -> polygon in it

    def tf_frames(self) -> tuple[str, ...]:
        return (self.params.polygon_frame,)

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        from scanbatch.tf.project import laser_points

        ok = np.ones(len(batch), bool)
        x, y = laser_points(batch)
        groups = batch.frame_groups()
        hit = None if len(groups) == 1 else np.zeros(batch.ranges.shape, bool)
        for frame, rows in groups:
            if frame not in self.in_frame:
                found = self._transform_polygon(frame, batch, rows, buffer_of(context), as_of(context, batch))
                if found is None:
                    ok[rows] = False
                    continue
                first, polygon = found
                ok[rows[:first]] = False
                self.in_frame[frame] = polygon
            vx, vy = self.in_frame[frame]
            if hit is None:  # one frame (the usual case): no copies of the rows
                hit = in_polygon(x, y, vx, vy) != self.params.invert
            else:
                hit[rows] = in_polygon(x[rows], y[rows], vx, vy) != self.params.invert
        if hit is None:
            hit = np.zeros(batch.ranges.shape, bool)
        return apply_hits(batch, hit, ok)

    def _transform_polygon(
        self, frame: str, batch: ScanBatch, rows: np.ndarray, buffer, versions: np.ndarray | None
    ) -> tuple | None:
        """(index in rows of the first scan whose lookup succeeds, polygon in ``frame``), or None."""
        versions = None if versions is None else versions[rows]
        found = buffer.lookup(frame, self.params.polygon_frame, batch.stamps_ns[rows], versions)
        good = np.flatnonzero(found.ok)
        failed = len(rows) if not len(good) else int(good[0])
        if failed:
            note_failures(buffer, "StaticLaserScanPolygonFilter", {found.error or "no transform": failed})
        if not len(good):
            return None
        k = int(good[0])
        vertices = np.stack([self.vx, self.vy, np.zeros_like(self.vx)], axis=1).astype(np.float64)
        moved = found.rotation[k].apply(vertices) + found.translation[k] if len(vertices) else vertices
        moved = moved.astype(np.float32)
        return k, (moved[:, 0].copy(), moved[:, 1].copy())
