"""The one place scans become batches, for the job, for ``Recording.scans`` and for plots.

A batch holds scans of one layout key (byte order, beam count, intensities count), at most ``batch_size`` of
them, and fewer where their payloads and the widest arrays a chain makes of them would pass BATCH_BYTES.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from scanbatch.codec import Layout, decode_scans, layout_of, message_dtype
from scanbatch.io import RawMessage
from scanbatch.scan import ScanBatch

# Memory (README, "Memory"): a batch's payloads and arrays stay near BATCH_BYTES whatever the beam count, and
# the scans waiting in every topic's batch together under PENDING_BYTES however many topics there are.
BATCH_BYTES = 8 << 20
PENDING_BYTES = 64 << 20

Pending = tuple[RawMessage, Layout]  # a scan waiting for its batch: its message and its payload's layout
Widest = Callable[[int, int], int]  # (beams, intensities) -> the most beams a scan has at any stage of a chain


def batch_key(layout: Layout) -> tuple[str, int, int]:
    """Scans batch together when they share byte order, beam count and intensities count."""
    return layout.variant, layout.beams, layout.n_intensities


class Budget:
    """Payload bytes waiting in the batches of several topics (one budget per job)."""

    def __init__(self) -> None:
        self.bytes = 0


def _widest(beams: int, n_intensities: int) -> int:
    return max(beams, n_intensities)


class Batcher:
    """One topic's scans in, batches out, in order: ``add`` returns the batches a scan completes."""

    def __init__(self, batch_size: int, widest: Widest | None = None, budget: Budget | None = None) -> None:
        self.batch_size = batch_size
        self.widest = widest or _widest
        self.budget = budget or Budget()
        self.pending: list[Pending] = []
        self._limit = batch_size  # scans in the batch being filled
        self._rows_of: dict[tuple[str, int, int], int] = {}

    def add(self, message: RawMessage, layout: Layout) -> list[list[Pending]]:
        """Queue a scan; a scan of another layout key first ends the batch before it."""
        done = []
        if self.pending and (last := self.pending[-1][1]) is not layout and batch_key(last) != batch_key(layout):
            done.append(self.take())
        self.pending.append((message, layout))
        self.budget.bytes += len(message.data)
        if len(self.pending) == 1:
            self._limit = self.rows(layout, len(message.data))
        if len(self.pending) >= self._limit:
            done.append(self.take())
        return done

    def take(self) -> list[Pending]:
        """The batch being filled, as it is (maybe empty)."""
        batch, self.pending = self.pending, []
        self.budget.bytes -= sum(len(message.data) for message, _ in batch)
        return batch

    def rows(self, layout: Layout, size: int) -> int:
        """Scans per batch for this layout: ``batch_size``, or fewer so that the batch's payloads and the widest
        arrays made of them stay within BATCH_BYTES."""
        key = batch_key(layout)
        rows = self._rows_of.get(key)
        if rows is None:
            per_scan = size + 8 * self.widest(layout.beams, layout.n_intensities)
            rows = self._rows_of[key] = max(1, min(self.batch_size, BATCH_BYTES // per_scan))
        return rows

    def split(self, scans: list[Pending]) -> Iterator[list[Pending]]:
        """Scans that may mix layouts (held back for their transforms) as batches, in order."""
        start = 0
        while start < len(scans):
            first = scans[start][1]
            limit = self.rows(first, len(scans[start][0].data))
            end = start + 1
            while end < len(scans) and end - start < limit and batch_key(scans[end][1]) == batch_key(first):
                end += 1
            yield scans[start:end]
            start = end


class Layouts:
    """``layout_of`` for many scans of a few layouts: each layout is read once, then known again by the bytes that
    fix it (encapsulation, frame_id length, beam and intensities counts, at the offsets it gives) and the payload's
    size, so that a scan is told for exactly what ``layout_of`` would tell it, at a fraction of the cost."""

    def __init__(self) -> None:
        self._known: dict[tuple[str, int, bytes, bytes], tuple[int, int, dict[bytes, Layout]]] = {}

    def of(self, data: bytes, encoding: str) -> Layout:
        """The payload's layout; CodecError if it is no well-formed LaserScan."""
        key = (encoding, len(data), data[0:2], data[12:16])
        known = self._known.get(key)
        if known is not None:
            beams_at, intensities_at, layouts = known
            counts = data[beams_at : beams_at + 4] + data[intensities_at : intensities_at + 4]
            layout = layouts.get(counts)
            if layout is not None:
                return layout
        layout = layout_of(data, encoding)
        fields = message_dtype(layout).fields
        assert fields is not None
        beams_at, intensities_at = fields["beams"][1], fields["n_intensities"][1]
        if known is None:
            known = self._known[key] = (beams_at, intensities_at, {})
        counts = data[beams_at : beams_at + 4] + data[intensities_at : intensities_at + 4]
        known[2][counts] = layout
        return layout


def decode_batch(scans: list[Pending]) -> ScanBatch:
    """A batch's scans as arrays, with their log times."""
    batch = decode_scans([message.data for message, _ in scans], [layout for _, layout in scans])
    batch.log_times_ns[:] = np.fromiter((message.log_time for message, _ in scans), np.int64, len(scans))
    return batch
