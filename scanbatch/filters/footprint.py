"""LaserScanFootprintFilter: remove the beams that hit the robot, a square around base_link."""

from __future__ import annotations

from dataclasses import dataclass

from scanbatch.filters.base import FilterContext, ScanFilter, at_least, at_most
from scanbatch.filters.kernels.frame_aware import STAMP_ZERO_NOTE, apply_hits, as_of, buffer_of, note_failures
from scanbatch.filters.params import param
from scanbatch.flavour import ROS1
from scanbatch.scan import ScanBatch

BASE_FRAME = "base_link"  # hard-coded in the C++


@dataclass(frozen=True, kw_only=True)
class FootprintParams:
    inscribed_radius: float = param(doc="half-width of the square around base_link whose beams are removed")


class LaserScanFootprintFilter(ScanFilter):
    """Set the range to NaN where the beam's point in base_link has |x| <= r and |y| <= r (a square).

    Only beams laser_geometry projects count (range_min <= r < range_max, finite). The scan fails
    (no output) when the transform laser -> base_link is missing at its start or end, and -- as in both
    C++ versions, whose index-channel check finds no point -- when no beam of it can be projected.
    The beam of a 1-beam scan projects to NaN (laser_geometry's ratio is 0 / 0), which the C++ square
    test (``not (x < -r or x > r or ...)``) counts as inside: it is always removed, as in the C++.
    """

    type_names = ("laser_filters/LaserScanFootprintFilter",)
    Params = FootprintParams
    differences = (
        "The frame is base_link, hard-coded as in the C++. Noetic projects through the legacy sensor_msgs/"
        "PointCloud path (interpolation ratio i / (n - 1)), ROS 2 through PointCloud2 (i * (1 / (n - 1))); the "
        "chain's flavour picks. As in the C++, a 1-beam scan's projectable beam is always removed: its "
        "interpolation ratio (0 / 0, or 0 * (1 / 0.0) in ROS 2) is NaN, so is its point, and every comparison of "
        "the square test is false. A scan with no projectable beam fails, as in the C++. "
        + STAMP_ZERO_NOTE
        + "Noetic's legacy projection caches its cos/sin table under angle_min, angle_max and angle_increment "
        "printed to 6 significant digits (and the beam count), so a later scan whose angles differ only past the "
        "6th digit reuses the first one's table; scanbatch computes every scan's own (reproducing the cache would "
        "turn valid points by up to about 1e-5 rad and make a scan's result depend on the scans before it). ROS "
        "2's PointCloud2 projection caches it on (beams, angle_min, angle_max); scanbatch uses angle_increment too."
    )

    def tf_frames(self) -> tuple[str, ...]:
        return (BASE_FRAME,)

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        from scanbatch.tf.project import project  # scipy loads when a frame-aware filter runs

        r = self.params.inscribed_radius
        buffer = buffer_of(context)
        legacy, versions = self.flavour == ROS1, as_of(context, batch)
        points = project(batch, BASE_FRAME, buffer, self.flavour, legacy=legacy, need_z=False, as_of=versions)
        note_failures(buffer, "LaserScanFootprintFilter", points)
        # inFootprint: not (x < -r or x > r or y < -r or y > r), float point vs double radius
        outside = (
            (points.x < at_least(-r)) | (points.x > at_most(r)) | (points.y < at_least(-r)) | (points.y > at_most(r))
        )
        hit = points.valid & ~outside
        ok = points.ok & points.valid.any(axis=1)
        return apply_hits(batch, hit, ok)
