"""LaserScanBoxFilter: remove the beams whose points fall inside (or outside) a box in another frame."""

from __future__ import annotations

from dataclasses import dataclass

from scanbatch.filters.base import FilterContext, ScanFilter, at_least, at_most
from scanbatch.filters.kernels.frame_aware import (
    ONE_BEAM_NOTE,
    STAMP_ZERO_NOTE,
    apply_hits,
    as_of,
    buffer_of,
    note_failures,
)
from scanbatch.filters.params import REQUIRED, param
from scanbatch.scan import ScanBatch


@dataclass(frozen=True, kw_only=True)
class BoxParams:
    box_frame: str = param("base_link", "frame of the box (Noetic's BoxFilter.cfg default)", ros2=REQUIRED)
    min_x: float = param(-1.0, "box lower x (strict)", ros2=REQUIRED)
    max_x: float = param(1.0, "box upper x (strict)", ros2=REQUIRED)
    min_y: float = param(-1.0, "box lower y (strict)", ros2=REQUIRED)
    max_y: float = param(1.0, "box upper y (strict)", ros2=REQUIRED)
    min_z: float = param(-1.0, "box lower z (strict)", ros2=REQUIRED)
    max_z: float = param(1.0, "box upper z (strict)", ros2=REQUIRED)
    invert: bool = param(False, "remove the beams outside the box instead")


class LaserScanBoxFilter(ScanFilter):
    """Set the range to NaN where the beam's point in box_frame lies strictly inside the box.

    Beams laser_geometry does not project (NaN, +-inf, r >= range_max, r < range_min) are never
    touched, with or without invert. The scan fails (no output) when the transform is missing at
    stamp + n * time_increment (the C++ waitForTransform) or at the scan's start or end (the projection).
    The beam of a 1-beam scan projects to NaN (laser_geometry's interpolation ratio is 0 * inf), which
    is never inside the box. A scan stamped 0 asks tf for the latest transforms (tf2's time 0).
    """

    type_names = ("laser_filters/LaserScanBoxFilter",)
    Params = BoxParams
    reconfigurable = ("box_frame", "min_x", "max_x", "min_y", "max_y", "min_z", "max_z", "invert")  # BoxFilter.cfg
    differences = (
        "Noetic takes missing parameters from BoxFilter.cfg (box_frame base_link, limits +-1); ROS 2 requires "
        "box_frame and all six limits. Transforms come from the recording's /tf and /tf_static (waiting, like the "
        "C++ waitForTransform, up to 1 s of log time). When the transform at the waitForTransform time exists but "
        "the projection's lookup at the scan's start or end fails, the C++ returns true with the scan unfiltered "
        "(up_and_running_ is set in configure()); scanbatch fails the scan instead (no output, counted), as for any "
        "missing transform. " + ONE_BEAM_NOTE + STAMP_ZERO_NOTE + "laser_geometry caches its cos/sin table on "
        "(beams, angle_min, angle_max) only; scanbatch computes it from angle_increment too."
    )

    def tf_frames(self) -> tuple[str, ...]:
        return (self.params.box_frame,)

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        from scanbatch.tf.project import project  # scipy loads when a frame-aware filter runs

        p = self.params
        buffer = buffer_of(context)
        points = project(batch, p.box_frame, buffer, self.flavour, wait=True, as_of=as_of(context, batch))
        note_failures(buffer, "LaserScanBoxFilter", points)
        # float point vs double limit, strict: x < max <=> x < at_least(max), x > min <=> x > at_most(min)
        z = points.heights()
        inside = (
            (points.x < at_least(p.max_x))
            & (points.x > at_most(p.min_x))
            & (points.y < at_least(p.max_y))
            & (points.y > at_most(p.min_y))
            & (z < at_least(p.max_z))
            & (z > at_most(p.min_z))
        )
        hit = points.valid & (~inside if p.invert else inside)
        return apply_hits(batch, hit, points.ok)
