"""ScanBatch: many LaserScans of one beam count as numpy arrays, the unit every filter works on."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

#: Nanoseconds in a second (stamps are handled as int64 nanosecond counts).
NS = 1_000_000_000

#: The float32 per-scan fields of sensor_msgs/LaserScan, in message order.
GEOMETRY_FIELDS = (
    "angle_min",
    "angle_max",
    "angle_increment",
    "time_increment",
    "scan_time",
    "range_min",
    "range_max",
)


@dataclass
class ScanBatch:
    """n LaserScans that share a beam count and an intensities count.

    ``ranges`` is ``(n, beams)`` and ``intensities`` ``(n, k)`` (k is the beam count, 0, or any other
    length the sender chose), both C-contiguous float32. Every other LaserScan field is a per-scan
    array of length n: real drivers change ``scan_time``/``time_increment`` from one message to the
    next, so they are not batch constants. ``index`` maps each scan back to its place in the input run
    (filters drop failed scans, so it need not be ``arange(n)``). ``ok`` is False for the scans a
    filter failed (laser_filters' ``update()`` returned false); the chain drops them.

    Filters never modify a batch they were given: they return a new one (see ``replace``).
    """

    ranges: np.ndarray
    intensities: np.ndarray
    angle_min: np.ndarray
    angle_max: np.ndarray
    angle_increment: np.ndarray
    time_increment: np.ndarray
    scan_time: np.ndarray
    range_min: np.ndarray
    range_max: np.ndarray
    stamp_sec: np.ndarray  # int64
    stamp_nsec: np.ndarray  # int64
    frame_id: np.ndarray  # object (str)
    seq: np.ndarray  # uint32 header.seq (ROS1; 0 for ROS 2)
    index: np.ndarray  # int64
    ok: np.ndarray  # bool
    log_times_ns: np.ndarray  # int64

    def __len__(self) -> int:
        return len(self.ranges)

    @property
    def beams(self) -> int:
        return self.ranges.shape[1]

    @property
    def stamps_ns(self) -> np.ndarray:
        """(n,) int64: each scan's header stamp in nanoseconds (sec * 1e9 + nsec)."""
        return self.stamp_sec.astype(np.int64) * NS + self.stamp_nsec.astype(np.int64)

    def replace(self, **changes: np.ndarray) -> ScanBatch:
        """A new batch with some fields swapped (the others are shared, not copied)."""
        return dataclasses.replace(self, **changes)

    def select(self, keep: np.ndarray | slice) -> ScanBatch:
        """The scans ``keep`` (a boolean mask, index array or slice) picks, as a new batch."""
        return ScanBatch(**{f.name: getattr(self, f.name)[keep] for f in dataclasses.fields(self)})

    def failed(self, failed: np.ndarray) -> ScanBatch:
        """This batch with the scans in ``failed`` marked as failed by the current filter."""
        return self.replace(ok=self.ok & ~failed)

    def frame_groups(self) -> list[tuple[str, np.ndarray]]:
        """The scans of each frame_id: (frame, increasing row indices), one entry per distinct frame.

        A batch whose scans share one frame (the usual case) is a single group of every row, found
        without sorting; otherwise the groups come in frame order (np.unique). Empty batch: no group.
        """
        n = len(self.frame_id)
        if n == 0:
            return []
        first = self.frame_id[0]
        if (self.frame_id == first).all():
            return [(str(first), np.arange(n))]
        frames, inverse = np.unique(self.frame_id, return_inverse=True)
        inverse = inverse.reshape(-1)
        rows = np.argsort(inverse, kind="stable")  # stable: each group's rows stay increasing
        bounds = np.cumsum(np.bincount(inverse, minlength=len(frames)))[:-1]
        return [(str(frame), part) for frame, part in zip(frames, np.split(rows, bounds), strict=True)]

    @staticmethod
    def concatenate(batches: list[ScanBatch]) -> ScanBatch:
        """Join batches of equal beam and intensities counts."""
        return ScanBatch(
            **{f.name: np.concatenate([getattr(b, f.name) for b in batches]) for f in dataclasses.fields(ScanBatch)}
        )

    @staticmethod
    def empty(n: int, beams: int, n_intensities: int, fill: bool = True) -> ScanBatch:
        """A zero-filled batch of n scans, to be filled in by a decoder or a simulator; with ``fill=False``
        ranges, intensities, geometry and stamps are left unset, for a decoder that writes them all."""
        new = np.zeros if fill else np.empty
        return ScanBatch(
            ranges=new((n, beams), np.float32),
            intensities=new((n, n_intensities), np.float32),
            **{name: new(n, np.float32) for name in GEOMETRY_FIELDS},
            stamp_sec=new(n, np.int64),
            stamp_nsec=new(n, np.int64),
            frame_id=np.full(n, "", dtype=object),
            seq=np.zeros(n, np.uint32),
            index=np.arange(n, dtype=np.int64),
            ok=np.ones(n, bool),
            log_times_ns=np.zeros(n, np.int64),
        )
