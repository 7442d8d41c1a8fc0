"""What a chain did to each scan: per filter the beams it changed, and which filter failed a scan.

Off by default; ``FilterChain.record()`` turns it on. Memory stays
small: a few integers per scan (int32 counts per filter, the beam count, the stamp), grown in blocks,
plus a copy of the one raw scan the chain changed most (for a report's scan figure).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from scanbatch.scan import ScanBatch

NOT_FAILED = -1
_BLOCK = 4096


class _Column:
    """A growable 1-D array (amortised doubling) written at arbitrary positions below its length."""

    def __init__(self, dtype: type, fill: int) -> None:
        self.data: np.ndarray = np.full(_BLOCK, fill, dtype)
        self.fill = fill
        self.size = 0

    def grow(self, size: int) -> None:
        if size > len(self.data):
            bigger = np.full(max(size, 2 * len(self.data)), self.fill, self.data.dtype)
            bigger[: self.size] = self.data[: self.size]
            self.data = bigger
        self.size = max(self.size, size)

    def view(self) -> np.ndarray:
        return self.data[: self.size]


class ChainRecorder:
    """Per-scan counts for one chain over a run, in input order (one row per scan the chain was given).

    ``changed`` is (scans, filters): beams each enabled filter changed or removed in that scan (0 when
    the scan never reached the filter); ``failed_by`` the index of the filter that failed the scan
    (``NOT_FAILED`` for scans that passed); ``beams`` the scan's input beam count; ``stamp_ns`` its
    header stamp. Filter indexes are those of ``FilterChain.stages``.
    """

    def __init__(self, names: list[str]) -> None:
        self.names = names  # the enabled filters' names, in chain order
        self.filters = filters = len(names)
        self._changed = [_Column(np.int32, 0) for _ in range(filters)]
        self._failed = _Column(np.int16, NOT_FAILED)
        self._beams = _Column(np.int32, 0)
        self._stamps = _Column(np.int64, 0)
        self._base = 0
        self._keys = np.zeros(0, np.int64)
        self._order: np.ndarray | None = None
        self._batch: ScanBatch | None = None
        self.context: Any = None  # the FilterContext to replay ``worst`` with (its batch's, narrowed to it)
        self._batch_context: Any = None
        self.worst: ScanBatch | None = None  # a 1-scan copy of the raw scan with the most beams changed
        self.worst_position = -1
        self._worst_count = -1

    def __len__(self) -> int:
        return self._beams.size

    @property
    def changed(self) -> np.ndarray:
        return np.stack([c.view() for c in self._changed], axis=1) if self.filters else np.zeros((len(self), 0))

    @property
    def failed_by(self) -> np.ndarray:
        return self._failed.view()

    @property
    def beams(self) -> np.ndarray:
        return self._beams.view()

    @property
    def stamp_ns(self) -> np.ndarray:
        return self._stamps.view()

    # -- called by FilterChain.runs --------------------------------------------------------------

    def begin(self, batch: ScanBatch, context: Any = None) -> None:
        """A new input batch: its scans get the next rows. ``context`` (the FilterContext) is kept for replays."""
        self._batch_context = context
        self._base = len(self)
        end = self._base + len(batch)
        for column in (*self._changed, self._failed, self._beams, self._stamps):
            column.grow(end)
        self._beams.data[self._base : end] = batch.beams
        self._stamps.data[self._base : end] = batch.stamps_ns
        self._order = None if _increasing(batch.index) else np.argsort(batch.index, kind="stable")
        self._keys = batch.index if self._order is None else batch.index[self._order]
        self._batch = batch

    def stage(self, filter_index: int, after: ScanBatch, per_scan: np.ndarray) -> None:
        """A filter's output for some scans of the batch: beams changed per scan, failed scans."""
        rows = self._rows(after.index)
        self._changed[filter_index].data[rows] = per_scan
        if not after.ok.all():
            self._failed.data[rows[~after.ok]] = filter_index

    def end(self) -> None:
        """The batch went through the chain: keep its most changed scan if it beats the run's so far."""
        batch, self._batch = self._batch, None
        if batch is None or not len(batch) or not self.filters:
            return
        rows = slice(self._base, self._base + len(batch))
        totals = np.stack([c.data[rows] for c in self._changed]).sum(axis=0, dtype=np.int64)
        best = int(np.argmax(totals))
        if totals[best] > self._worst_count:
            self._worst_count = int(totals[best])
            self.worst = batch.select(np.array([best]))
            self.context = _for_scan(self._batch_context, int(batch.index[best]))
            self.worst.index = np.zeros(1, np.int64)
            self.worst_position = self._base + best

    def _rows(self, index: np.ndarray) -> np.ndarray:
        at = np.searchsorted(self._keys, index)
        return self._base + (at if self._order is None else self._order[at])


def _for_scan(context: Any, index: int) -> Any:
    """``context`` for a replay of one scan of its batch: tf_as_of (by ``index``) cut down to that scan's."""
    versions = getattr(context, "tf_as_of", None)
    return context if versions is None else dataclasses.replace(context, tf_as_of=versions[index : index + 1])


def _increasing(index: np.ndarray) -> bool:
    return len(index) < 2 or bool(np.all(index[1:] > index[:-1]))
