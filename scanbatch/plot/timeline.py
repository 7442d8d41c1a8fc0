"""A topic's run as time series: per filter the share of beams it changed in each scan, and dropped scans."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scanbatch.chain.record import NOT_FAILED, ChainRecorder
from scanbatch.scan import NS


@dataclass
class Timeline:
    """One row per input scan, in input order; one column per filter (``names``)."""

    topic: str
    names: list[str]
    stamp_ns: np.ndarray  # (n,) int64 header stamps
    beams: np.ndarray  # (n,) input beam counts
    changed: np.ndarray  # (n, filters) beams each filter changed or removed in that scan
    failed_by: np.ndarray  # (n,) the filter that failed (dropped) the scan, NOT_FAILED where none did
    # (n, filters): the scans each filter passed unchanged while switched off (its windows, its condition)
    inactive: np.ndarray | None = field(default=None)

    @classmethod
    def from_recorder(cls, topic: str, recorder: ChainRecorder) -> Timeline:
        return cls(
            topic,
            recorder.names,
            recorder.stamp_ns,
            recorder.beams,
            recorder.changed,
            recorder.failed_by,
            recorder.inactive,
        )

    @property
    def switched(self) -> list[int]:
        """The filters that were switched off for some scans."""
        if self.inactive is None:
            return []
        return [stage for stage in range(len(self.names)) if self.inactive[:, stage].any()]

    def active_spans(self, stage: int) -> list[tuple[float, float]]:
        """(from, to) on the ``x`` axis of each run of scans a filter was on for (to: the next scan's x)."""
        on = np.ones(len(self), bool) if self.inactive is None else ~self.inactive[:, stage]
        x = self.x
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
        return [(float(x[a]), float(x[min(b, len(x) - 1)])) for a, b in zip(edges[::2], edges[1::2], strict=True)]

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def by_stamp(self) -> bool:
        """Whether the stamps make a time axis (False when they do not move: then the axis is the scan number)."""
        return len(self) > 1 and bool(self.stamp_ns.max() > self.stamp_ns.min())

    @property
    def x(self) -> np.ndarray:
        """Seconds after the first scan's stamp, or scan numbers (see ``by_stamp``)."""
        if not self.by_stamp:
            return np.arange(len(self), dtype=np.float64)
        return (self.stamp_ns - self.stamp_ns[0]) / NS

    @property
    def share(self) -> np.ndarray:
        """(n, filters): percent of the scan's beams each filter changed."""
        beams = np.maximum(self.beams, 1)[:, None]
        return 100.0 * self.changed / beams

    @property
    def dropped(self) -> np.ndarray:
        return self.failed_by != NOT_FAILED
