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


def buffer_of(context: FilterContext) -> TransformBuffer:
    """The context's transforms; without any, an empty buffer (a frame then only transforms into itself)."""
    from scanbatch.tf.buffer import TransformBuffer

    return context.tf if context.tf is not None else TransformBuffer()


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
