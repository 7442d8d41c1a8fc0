"""When the scans of a topic whose chain needs transforms may be filtered, in one pass over the recording.

Transforms arrive interleaved with the scans (a scan at t needs /tf samples after t to interpolate),
so the pipeline holds such scans back. A held scan is released once the buffer can answer for it (the
frames are connected and every dynamic transform between them has a sample at or after the scan's
last lookup time), or once the recording's log time has moved more than ``wait`` past the scan's own log time
(laser_filters' waitForTransform gives up after 1 s, checking once more at its deadline: a transform
logged exactly ``wait`` after the scan still counts; without it the scan fails), or at the end of the
input. Released scans keep their order.

Each released scan keeps the buffer version of its release: that is when a live node would have looked
its transforms up, which matters for a scan stamped 0, whose lookups ask for "the latest" transforms
(tf2's time 0) -- the ones in the buffer then, not those read by the time its batch is filtered.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from scanbatch.codec import Layout, frame_text, message_dtype
from scanbatch.scan import NS

if TYPE_CHECKING:  # the buffer (and scipy) load only when a chain needs transforms
    from scanbatch.tf.buffer import TransformBuffer

DEFAULT_WAIT_NS = NS  # laser_filters' waitForTransform timeout (1 s)
CACHE_NS = 10 * NS  # tf's default cache time: transforms this much older than the scans still due are dropped


class Need(NamedTuple):
    frame: str
    time_ns: int  # the latest time a lookup for this scan asks for
    stamp_ns: int
    deadline_ns: int  # the last log time the scan waits for (a message logged then is still seen)
    version: int | None = None  # the buffer version when the scan was released


def scan_need(data: bytes, layout: Layout, log_time: int, wait_ns: int) -> Need:
    """What a raw LaserScan payload will ask the buffer for: its frame, up to stamp + n * time_increment."""
    record = np.frombuffer(data, dtype=message_dtype(layout), count=1)[0]
    stamp = int(record["sec"]) * NS + int(record["nsec"])
    span = float(record["geometry"][3]) * (layout.beams + 1)  # one increment beyond the box filter's wait time
    span_ns = int(np.ceil(span * 1e9)) if 0.0 < span < 1e6 else 0
    frame = frame_text(record["frame"].tobytes()) if layout.frame_len else ""
    return Need(frame, stamp + span_ns, stamp, log_time + wait_ns)


class TfGate:
    """The held scans of one topic: how many of them (from the oldest) can be filtered now."""

    def __init__(self, buffer: TransformBuffer, targets: tuple[str, ...], wait_ns: int = DEFAULT_WAIT_NS) -> None:
        self.buffer = buffer
        self.targets = targets
        self.wait_ns = wait_ns
        self.needs: deque[Need] = deque()
        self.ready = 0  # this many of the oldest held scans may go
        self.urgent = False  # one of them gave up waiting: filter now, before later transforms could answer it
        self._blocked: tuple[Need, int] | None = None  # the scan found waiting, and the buffer version then

    def admit(self, data: bytes, layout: Layout, log_time: int) -> None:
        self.needs.append(scan_need(data, layout, log_time, self.wait_ns))

    def advance(self, now_ns: int) -> int:
        """Release what the buffer can answer now, or what has waited long enough; returns ``ready``."""
        version = self.buffer.version
        while self.ready < len(self.needs):
            need = self.needs[self.ready]
            blocked = self._blocked is not None and self._blocked[0] is need and self._blocked[1] == version
            if blocked and now_ns <= need.deadline_ns:
                break  # no new transform since this scan was found waiting
            if any(self.buffer.waiting(t, need.frame, need.time_ns) for t in self.targets):
                if now_ns <= need.deadline_ns:
                    self._blocked = (need, version)
                    break
                self.urgent = True
            self.needs[self.ready] = need._replace(version=version)
            self.ready += 1
        return self.ready

    def taken(self, count: int) -> np.ndarray:
        """The oldest ``count`` held scans were filtered; their release versions (now, for unreleased ones)."""
        versions = np.empty(count, np.int64)
        for k in range(count):
            version = self.needs.popleft().version
            versions[k] = self.buffer.version if version is None else version
        self.ready = max(0, self.ready - count)
        if not self.ready:
            self.urgent = False
        return versions

    def oldest_stamp(self) -> int | None:
        return min((n.stamp_ns for n in self.needs), default=None)
