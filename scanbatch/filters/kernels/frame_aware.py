"""What the frame-aware filters (box, polygon, footprint) share: the buffer, failing scans, removing beams.

The frame-aware filters import scanbatch.tf's buffer and projection (and so scipy) only when they run,
so that loading the filter registry, and every chain without them, costs nothing more.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

if TYPE_CHECKING:
    from scanbatch.tf.buffer import TransformBuffer
    from scanbatch.tf.project import Projection

#: ``differences`` notes shared by the frame-aware filters.
ONE_BEAM_NOTE = (
    "As in the C++, the beam of a 1-beam scan projects to NaN (laser_geometry's interpolation ratio is 0 * (1 / 0.0) "
    "there, and tf's setInterpolate3 makes the point NaN), which is never inside: without invert it is never removed, "
    "with invert it always is (when projectable). "
)
STAMP_ZERO_NOTE = (
    'A scan stamped 0 is looked up at tf2\'s time 0, "the latest": the newest time all the dynamic transforms on its '
    "path have, among the transforms read when the scan stopped waiting for them (when a live node would look it up; "
    "live, the result depends on message timing). Its end time (and the box/polygon waitForTransform time) is 0 too "
    "only when (n - 1) * time_increment (n * time_increment) is; else it is that long after the epoch, which a path "
    "with dynamic transforms cannot answer, so the scan fails, as in the C++. "
)


def buffer_of(context: FilterContext) -> TransformBuffer:
    """The context's transforms; without any, an empty buffer (a frame then only transforms into itself)."""
    from scanbatch.tf.buffer import TransformBuffer

    return context.tf if context.tf is not None else TransformBuffer()


def as_of(context: FilterContext, batch: ScanBatch) -> np.ndarray | None:
    """The buffer version at which each scan of ``batch`` looks "the latest" transforms up (None: now)."""
    versions = context.tf_as_of
    if versions is None or (len(batch) and int(batch.index.max()) >= len(versions)):
        return None
    return versions[batch.index]


def apply_hits(batch: ScanBatch, hit: np.ndarray, ok: np.ndarray) -> ScanBatch:
    """Ranges set to NaN where ``hit``; scans whose transform lookup failed (``~ok``) fail, as update() false."""
    ranges = np.where(hit & ok[:, None], np.float32(np.nan), batch.ranges) if hit.any() else batch.ranges
    out = batch.replace(ranges=ranges)
    return out if ok.all() else out.failed(~ok)


def note_failures(buffer: TransformBuffer, who: str, projection: Projection | dict[str, int]) -> None:
    """Count the scans a lookup failed, by reason, for the run summary."""
    errors = projection if isinstance(projection, dict) else projection.errors
    for reason, count in errors.items():
        if count:
            buffer.failures[f"{who}: {reason}"] += count
