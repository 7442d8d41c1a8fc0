"""The regions the frame-aware filters remove beams in (footprint, box, polygon), as outlines in the laser frame.

Told by the filter's type name and parameters, so any implementation with those parameters draws:
LaserScanFootprintFilter (a square of half-width inscribed_radius around base_link),
LaserScanBoxFilter (min/max x/y in box_frame; z is not drawn), LaserScanPolygonFilter and
StaticLaserScanPolygonFilter (polygon in polygon_frame, padded as laser_filters pads it). An outline
in another frame than the scan's is moved into it with the recording's transform at the scan's stamp
when one is at hand; otherwise it is drawn as if its frame were the laser's, with a note saying so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.chain.chain import FilterChain


@dataclass
class Shape:
    stage: int  # the filter's index in the chain's stages (its colour)
    name: str
    kind: str  # footprint, box, polygon
    frame: str
    x: np.ndarray  # closed outline (first point repeated at the end)
    y: np.ndarray
    note: str = ""  # set when the outline could not be moved into the laser frame


def chain_shapes(chain: FilterChain, laser_frame: str, stamp_ns: int, tf: Any = None) -> list[Shape]:
    """The outlines of the chain's frame-aware filters, in ``laser_frame`` where a transform allows."""
    shapes = []
    for stage, (filt, stats) in enumerate(chain.stages):
        outline = _outline(stats.type.split("/")[-1], filt.params)
        if outline is None:
            continue
        kind, frame, x, y = outline
        shape = Shape(stage, stats.name, kind, frame, np.append(x, x[0]), np.append(y, y[0]))
        _to_laser(shape, laser_frame, stamp_ns, tf)
        shapes.append(shape)
    return shapes


def _outline(type_name: str, p: Any) -> tuple[str, str, np.ndarray, np.ndarray] | None:
    if type_name == "LaserScanFootprintFilter":
        r = float(p.inscribed_radius)
        return "footprint", "base_link", np.array([-r, r, r, -r]), np.array([-r, -r, r, r])
    if type_name == "LaserScanBoxFilter":
        x0, x1, y0, y1 = (float(getattr(p, k)) for k in ("min_x", "max_x", "min_y", "max_y"))
        return "box", str(p.box_frame), np.array([x0, x1, x1, x0]), np.array([y0, y0, y1, y1])
    if type_name in ("LaserScanPolygonFilter", "StaticLaserScanPolygonFilter"):
        points = np.array(p.polygon, dtype=np.float64).reshape(-1, 2)
        if not len(points):
            return None
        points = points + np.sign(points) * float(getattr(p, "polygon_padding", 0.0))
        return "polygon", str(p.polygon_frame), points[:, 0], points[:, 1]
    return None


def _to_laser(shape: Shape, laser_frame: str, stamp_ns: int, tf: Any) -> None:
    if shape.frame.lstrip("/") == laser_frame.lstrip("/"):
        return
    lookup = getattr(tf, "lookup", None)
    if lookup is not None:
        result = lookup(laser_frame.lstrip("/"), shape.frame.lstrip("/"), np.array([stamp_ns], np.int64))
        if bool(result.ok[0]):
            points = np.stack([shape.x, shape.y, np.zeros_like(shape.x)], axis=1)
            moved = result.rotation[0].apply(points) + result.translation[0]
            shape.x, shape.y = moved[:, 0], moved[:, 1]
            return
    shape.note = f"{shape.name}: {shape.kind} drawn in {shape.frame} coordinates (no transform to {laser_frame})"
