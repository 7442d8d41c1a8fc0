"""Reading what a plot needs from a recording: the messages of a few topics, one scan, scan pairs.

Only the wanted topics' messages are taken out (chunks through their index), and reading stops as
soon as the plot has what it needs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanbatch.codec import CodecError, decode_scans, layout_of
from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io import Connection, Extra, RawMessage, Reader
from scanbatch.job.topics import check_scan_topic
from scanbatch.plot.trace import trace_pair
from scanbatch.scan import NS, ScanBatch

PENDING_LIMIT = 8192  # raw scans waiting for their filtered twin; older ones count as dropped


class TopicMessages:
    """The messages of the connections ``wanted`` accepts, in file order; ``seen`` keeps every topic met.

    With ``decide`` (the plot's topic is not chosen yet), LaserScan connections are put to ``wanted``
    only once ``decide`` has run, with the connections met so far: before the first other record when
    the recording lists every connection first (an index), else before the first scan's message.
    """

    def __init__(
        self,
        reader: Reader,
        wanted: Callable[[Connection], bool],
        decide: Callable[[dict[str, Connection]], None] | None = None,
    ) -> None:
        self.reader = reader
        self.wanted = wanted
        self.decide = decide
        self.seen: dict[str, Connection] = {}
        self.on_connection: Callable[[Connection], None] | None = None
        self.damaged_chunks = 0

    def __iter__(self) -> Iterator[RawMessage]:
        ids: set[int] = set()
        undecided: list[Connection] = []  # LaserScan connections met before decide() ran
        for record in self.reader.records():
            if isinstance(record, Connection):
                self.seen.setdefault(record.topic, record)
                if self.on_connection is not None:
                    self.on_connection(record)
                if self.decide is not None and record.is_laserscan:
                    undecided.append(record)
                elif self.wanted(record):
                    ids.add(record.id)
                continue
            if isinstance(record, Extra):
                continue
            if self.decide is not None and self._due(record, undecided):
                self._decided(undecided, ids)
            if isinstance(record, RawMessage):
                if record.connection.id in ids:
                    yield record
            elif chosen := record.channel_ids & ids:
                try:
                    yield from record.messages_of(chosen)
                except DamagedInputError:
                    self.damaged_chunks += 1
        if self.decide is not None:
            self._decided(undecided, ids)

    def _due(self, record: Any, undecided: list[Connection]) -> bool:
        if self.reader.info.connections_first:
            return True
        scans = {c.id for c in undecided}
        return record.connection.id in scans if isinstance(record, RawMessage) else bool(record.channel_ids & scans)

    def _decided(self, undecided: list[Connection], ids: set[int]) -> None:
        decide, self.decide = self.decide, None
        if decide is not None:
            decide(self.seen)
        ids.update(c.id for c in undecided if self.wanted(c))

    def check_scan_topic(self, topic: str) -> None:
        """The topic must be in the recording and hold LaserScans (else a clear error, exit 2)."""
        check_scan_topic(topic, self.seen, "; choose one with --topic")


def default_scan_topic(seen: dict[str, Connection], outputs: bool, filtered_topic: str | None = None) -> str:
    """The topic to plot without --topic: the recording's only LaserScan topic, else /scan.

    ``outputs``: the recording is a ``scanbatch filter`` output, whose filtered topics (``T_filtered``
    beside ``T``, or ``filtered_topic``) are not candidates.
    """
    scans = [topic for topic, connection in seen.items() if connection.is_laserscan]
    if outputs:
        names = set(scans)
        scans = [t for t in scans if t != filtered_topic and not (t.endswith("_filtered") and t[:-9] in names)]
    if len(scans) == 1:
        return scans[0]
    if not scans or "/scan" in scans:
        return "/scan"  # (with none, the plot then says the recording has no /scan and which topics it has)
    listed = ", ".join(sorted(scans))
    raise ScanbatchError(f"the recording has several LaserScan topics ({listed}); choose one with --topic")


def decode_one(message: RawMessage) -> ScanBatch | None:
    """A scan message as a 1-scan batch, or None when it is no well-formed LaserScan."""
    try:
        layout = layout_of(message.data, message.connection.encoding)
    except CodecError:
        return None
    return decode_scans([message.data], [layout])


def stamp_ns(scan: ScanBatch) -> int:
    """A 1-scan batch's header stamp."""
    return int(scan.stamps_ns[0])


@dataclass
class Picked:
    """The scan to plot: its message, decoded, its number on the topic and its time after the topic's first."""

    message: RawMessage
    scan: ScanBatch
    number: int
    seconds: float


class ScanPicker:
    """Finds the scan ``--index N`` (0-based) or the one whose stamp is nearest ``--at SECONDS`` after the first.

    Feed it the topic's scans in order with ``offer``; it answers with the scans that come before the
    pick (for a stateful chain to see) and knows when the pick is settled.
    """

    def __init__(self, index: int | None, at: float | None) -> None:
        self.index = 0 if index is None and at is None else index
        self.at = at
        self.count = 0
        self.first_ns: int | None = None
        self.held: Picked | None = None  # the latest scan, not yet known to be before the pick
        self.picked: Picked | None = None

    def offer(self, message: RawMessage, scan: ScanBatch) -> list[Picked]:
        """Take the next scan; return the scans now known to come before the pick."""
        if self.first_ns is None:
            self.first_ns = stamp_ns(scan)
        candidate = Picked(message, scan, self.count, (stamp_ns(scan) - self.first_ns) / NS)
        self.count += 1
        if self.index is not None:
            if candidate.number == self.index:
                self.picked = candidate
                return []
            return [candidate]
        before, self.held = self.held, candidate
        assert self.at is not None  # no --index: --at
        if candidate.seconds >= self.at:
            if before is not None and self.at - before.seconds <= candidate.seconds - self.at:
                self.picked = before
                return []
            self.picked = candidate
            return [before] if before is not None else []
        return [before] if before is not None else []

    def finish(self, topic: str) -> Picked:
        """The pick at the end of the topic: ``--at`` up to half a scan period past the last scan takes it."""
        if self.picked is None and self.at is not None and self.held is not None:
            last = self.held.seconds
            slack = last / (self.count - 1) / 2 if self.count > 1 else 0.0
            if self.at > last + slack:
                raise ScanbatchError(
                    f"--at {self.at:g}: topic {topic} spans 0 .. {last:.3f} s after its first scan ({self.count} scans)"
                )
            self.picked = self.held
        if self.picked is None:
            if self.count == 0:
                raise ScanbatchError(f"topic {topic} has no decodable LaserScan")
            raise ScanbatchError(f"--index {self.index}: topic {topic} has {self.count} scans (0..{self.count - 1})")
        return self.picked


@dataclass
class PairCounts:
    """Raw scans against their filtered twins over a recording: per raw scan, beams changed and dropped."""

    stamps: list[int] = field(default_factory=list)
    beams: list[int] = field(default_factory=list)
    changed: list[int] = field(default_factory=list)
    dropped: list[bool] = field(default_factory=list)
    unmatched_filtered: int = 0


def pair_counts(messages: Iterator[RawMessage], topic: str, filtered_topic: str) -> PairCounts:
    """Match each raw scan with its filtered twin; a raw scan without one was dropped by the chain.

    The twin has the raw scan's log time (``scanbatch filter`` writes it so) or its header stamp (the
    laser_filters node keeps the stamp, except LaserScanAngularBoundsFilter, which moves it).
    """
    counts = PairCounts()
    twins = _Twins()
    for message in messages:
        scan = decode_one(message)
        if scan is None:
            continue
        if message.connection.topic == topic:
            row = len(counts.stamps)
            counts.stamps.append(stamp_ns(scan))
            counts.beams.append(scan.beams)
            counts.changed.append(0)
            counts.dropped.append(True)
            twins.add(row, message.log_time, scan)
        elif message.connection.topic == filtered_topic:
            found = twins.take(message.log_time, stamp_ns(scan))
            if found is None:
                counts.unmatched_filtered += 1
                continue
            row, raw = found
            counts.dropped[row] = False
            counts.changed[row] = trace_pair(raw, scan, filtered_topic).counts[0]
    return counts


class _Twins:
    """Raw scans waiting for their filtered twin, found by log time or header stamp (at most PENDING_LIMIT)."""

    def __init__(self) -> None:
        self.rows: dict[int, tuple[int, int, ScanBatch]] = {}  # row -> (log time, stamp, scan), oldest first
        self.by_key: dict[tuple[str, int], list[int]] = {}

    def add(self, row: int, log_time: int, scan: ScanBatch) -> None:
        stamp = stamp_ns(scan)
        self.rows[row] = (log_time, stamp, scan)
        self.by_key.setdefault(("log", log_time), []).append(row)
        self.by_key.setdefault(("stamp", stamp), []).append(row)
        if len(self.rows) > PENDING_LIMIT:
            self._remove(next(iter(self.rows)))

    def take(self, log_time: int, stamp: int) -> tuple[int, ScanBatch] | None:
        for key in (("log", log_time), ("stamp", stamp)):
            rows = self.by_key.get(key)
            if rows:
                row = rows[0]
                scan = self.rows[row][2]
                self._remove(row)
                return row, scan
        return None

    def _remove(self, row: int) -> None:
        log_time, stamp, _ = self.rows.pop(row)
        for key in (("log", log_time), ("stamp", stamp)):
            rows = self.by_key[key]
            rows.remove(row)
            if not rows:
                del self.by_key[key]


def as_arrays(counts: PairCounts) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.array(counts.stamps, np.int64),
        np.array(counts.beams, np.int64),
        np.array(counts.changed, np.int64).reshape(-1, 1),
        np.array(counts.dropped, bool),
    )
