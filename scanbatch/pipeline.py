"""The job: read a recording, filter its scans in batches, write them beside every original message."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.config import ChainConfig
from scanbatch.codec import CodecError, Layout, decode_scans, encode_scans, layout_of
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Connection, Extra, RawMessage, Reader, Writer

DEFAULT_BATCH_SIZE = 256


@dataclass
class FilterOptions:
    """What to filter and how. ``chains`` maps a topic to its chain; the key None is the default chain."""

    chains: dict[str | None, ChainConfig]
    topics: tuple[str, ...] = ()
    output_topics: dict[str, str] = field(default_factory=dict)
    replace: bool = False
    disabled: tuple[str, ...] = ()
    compat: str | None = None
    batch_size: int = DEFAULT_BATCH_SIZE


@dataclass
class TopicSummary:
    topic: str
    output_topic: str
    chain: str
    scans_in: int = 0
    scans_out: int = 0
    scans_dropped: int = 0  # a filter failed them: no output message, as laser_filters publishes none
    scans_undecodable: int = 0  # not a well-formed LaserScan: copied, not filtered
    filters: list[FilterStats] = field(default_factory=list)


@dataclass
class RunSummary:
    input: str
    output: str
    input_format: str
    output_format: str
    messages_in: int = 0
    messages_written: int = 0
    seconds: float = 0.0
    topics: list[TopicSummary] = field(default_factory=list)


class _TopicRun:
    """One scan topic: its chain, its output connection(s), and the run of scans waiting for a batch."""

    def __init__(self, topic: str, output_topic: str, chain: FilterChain, chain_name: str, batch_size: int) -> None:
        self.chain = chain
        self.batch_size = batch_size
        self.summary = TopicSummary(topic, output_topic, chain_name, filters=chain.stats)
        self.output_handle: Any = None  # the filtered topic's connection (not with --replace)
        self.pending: list[tuple[RawMessage, Layout]] = []

    def add(self, message: RawMessage, layout: Layout, emit: Callable[[RawMessage, bytes], None]) -> None:
        """Queue a scan; a scan of another beam count (or byte order) first flushes the run before it."""
        if self.pending and _batch_key(self.pending[-1][1]) != _batch_key(layout):
            self.flush(emit)
        self.pending.append((message, layout))
        if len(self.pending) >= self.batch_size:
            self.flush(emit)

    def flush(self, emit: Callable[[RawMessage, bytes], None]) -> None:
        """Filter the pending run and emit one payload per scan that passed the chain."""
        if not self.pending:
            return
        messages = [m for m, _ in self.pending]
        layouts = [layout for _, layout in self.pending]
        self.pending = []
        batch = decode_scans([m.data for m in messages], layouts)
        runs = self.chain.runs(batch, FilterContext())  # several when a filter changed beam counts unevenly
        passed = sum(len(out) for out in runs)
        self.summary.scans_dropped += len(batch) - passed
        self.summary.scans_out += passed
        for out in runs:
            for index, payload in zip(out.index.tolist(), encode_scans(out, layouts[0].variant)):
                emit(messages[index], payload)


def run_filter(
    reader: Reader,
    writer: Writer,
    options: FilterOptions,
    output: str,
    output_format: str,
    progress: Callable[[int], None] | None = None,
) -> RunSummary:
    """Copy every record of ``reader`` to ``writer`` and add the filtered scans; return what was done."""
    started = time.perf_counter()
    summary = RunSummary(reader.info.path, output, reader.info.family, output_format)
    handles: dict[int, Any] = {}  # input connection id -> output handle
    runs: dict[str, _TopicRun] = {}  # scan topic -> its run
    scan_connections: dict[int, _TopicRun] = {}
    seen_topics: dict[str, Connection] = {}

    def emit(message: RawMessage, payload: bytes) -> None:
        run = scan_connections[message.connection.id]
        handle = handles[message.connection.id] if options.replace else run.output_handle
        writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
        summary.messages_written += 1

    for record in reader.records():
        if isinstance(record, RawMessage):
            summary.messages_in += 1
            run = scan_connections.get(record.connection.id)
            if run is not None:
                run.summary.scans_in += 1
                try:
                    layout = layout_of(record.data, record.connection.encoding)
                except CodecError:
                    run.summary.scans_undecodable += 1
                    layout = None
                if layout is not None:
                    run.add(record, layout, emit)
                    if options.replace:
                        continue
            writer.write(
                handles[record.connection.id], record.log_time, record.publish_time, record.data, record.sequence
            )
            summary.messages_written += 1
            if progress and summary.messages_in % 1000 == 0:
                progress(summary.messages_in)
        elif isinstance(record, Connection):
            if record.topic in {r.summary.output_topic for r in runs.values() if r.output_handle is not None}:
                raise _taken(record.topic)
            seen_topics.setdefault(record.topic, record)
            handles[record.id] = writer.add_connection(record, record.topic)
            if _selected(record, options):
                run = runs.get(record.topic)
                if run is None:
                    run = runs[record.topic] = _new_run(record, options)
                    if not options.replace:
                        if run.summary.output_topic in seen_topics:
                            raise _taken(run.summary.output_topic)
                        run.output_handle = writer.add_connection(record, run.summary.output_topic)
                scan_connections[record.id] = run
        elif isinstance(record, Extra):
            writer.copy_extra(record)
    for run in runs.values():
        run.flush(emit)
    _check_selection(options, seen_topics)
    summary.topics = [run.summary for run in runs.values()]
    summary.seconds = time.perf_counter() - started
    if progress:
        progress(summary.messages_in)
    return summary


def _selected(connection: Connection, options: FilterOptions) -> bool:
    wanted = set(options.topics) | {t for t in options.chains if t is not None}
    if wanted:
        return connection.topic in wanted and connection.is_laserscan
    return connection.is_laserscan


def _new_run(connection: Connection, options: FilterOptions) -> _TopicRun:
    topic = connection.topic
    config = options.chains.get(topic) or options.chains.get(None)
    if config is None:
        raise ScanbatchError(f"no chain for topic {topic}: give --chain FILE or --chain {topic}=FILE")
    output_topic = topic if options.replace else options.output_topics.get(topic, f"{topic}_filtered")
    chain = FilterChain(config, options.disabled, options.compat)
    return _TopicRun(topic, output_topic, chain, config.source, options.batch_size)


def _batch_key(layout: Layout) -> tuple[str, int, int]:
    """Scans batch together when they share byte order, beam count and intensities count."""
    return layout.variant, layout.beams, layout.n_intensities


def _taken(topic: str) -> ScanbatchError:
    return ScanbatchError(
        f"the input already has topic {topic}, where filtered scans would go; "
        "choose another name with --output-topic SRC=DST or use --replace"
    )


def _check_selection(options: FilterOptions, seen: dict[str, Connection]) -> None:
    """Every topic the user named must exist and hold LaserScans."""
    named = list(options.topics) + [t for t in options.chains if t is not None] + list(options.output_topics)
    for topic in dict.fromkeys(named):
        if topic not in seen:
            known = ", ".join(sorted(t for t, c in seen.items() if c.is_laserscan)) or "none"
            raise ScanbatchError(f"topic {topic} is not in the recording (LaserScan topics: {known})")
        if not seen[topic].is_laserscan:
            raise ScanbatchError(f"topic {topic} holds {seen[topic].msgtype}, not sensor_msgs/LaserScan")
