"""The job: read a recording, filter its scans in batches, write them beside every original message."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.record import ChainRecorder
from scanbatch.codec import CodecError, Layout, decode_scans, encode_groups, layout_of
from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Connection, Extra, RawMessage, Reader, Writer
from scanbatch.io.recording import Chunk, DamageLog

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
    recorders: dict[str, ChainRecorder] | None = None  # plot/report: given, filled with one per scan topic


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
    damage: list[str] = field(default_factory=list)  # what was damaged in the input, and what became of it
    data_lost: bool = False  # some of the input could not be read


# Writes filtered scans: the input messages they replace and one payload row per message.
Emit = Callable[[list[RawMessage], np.ndarray], None]


class _TopicRun:
    """One scan topic: its chain, its output connection(s), and the run of scans waiting for a batch."""

    def __init__(self, topic: str, output_topic: str, chain: FilterChain, chain_name: str, batch_size: int) -> None:
        self.chain = chain
        self.batch_size = batch_size
        self.summary = TopicSummary(topic, output_topic, chain_name, filters=chain.stats)
        self.output_handle: Any = None  # the filtered topic's connection (not with --replace)
        self.pending: list[tuple[RawMessage, Layout]] = []

    def add(self, message: RawMessage, layout: Layout, emit: Emit) -> None:
        """Queue a scan; a scan of another beam count (or byte order) first flushes the run before it."""
        if self.pending and _batch_key(self.pending[-1][1]) != _batch_key(layout):
            self.flush(emit)
        self.pending.append((message, layout))
        if len(self.pending) >= self.batch_size:
            self.flush(emit)

    def flush(self, emit: Emit) -> None:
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
            for rows, payloads in encode_groups(out, layouts[0].variant):
                emit([messages[i] for i in out.index[rows].tolist()], payloads)


def run_filter(
    reader: Reader,
    writer: Writer,
    options: FilterOptions,
    output: str,
    output_format: str,
    progress: Callable[[int], None] | None = None,
) -> RunSummary:
    """Copy every record of ``reader`` to ``writer`` and add the filtered scans; return what was done."""
    job = _FilterJob(writer, options, RunSummary(reader.info.path, output, reader.info.family, output_format))
    job.damage = reader.damage
    started = time.perf_counter()
    for record in reader.records():
        if isinstance(record, RawMessage):
            job.message(record)
        elif isinstance(record, Connection):
            job.connection(record)
        elif isinstance(record, Extra):
            writer.copy_extra(record)
        else:
            job.chunk(record)
        if progress and job.summary.messages_in >= job.reported + 1000:
            job.reported = job.summary.messages_in
            progress(job.reported)
    summary = job.finish()
    summary.seconds = time.perf_counter() - started
    if progress:
        progress(summary.messages_in)
    return summary


class _FilterJob:
    """The state of one run: output handles per input connection and one _TopicRun per scan topic."""

    def __init__(self, writer: Writer, options: FilterOptions, summary: RunSummary) -> None:
        self.writer = writer
        self.options = options
        self.summary = summary
        self.handles: dict[int, Any] = {}  # input connection id -> output handle
        self.runs: dict[str, _TopicRun] = {}  # scan topic -> its run
        self.scan_runs: dict[int, _TopicRun] = {}  # input connection id -> its topic's run
        self.seen_topics: dict[str, Connection] = {}
        self.reported = 0
        self.damage = DamageLog(summary.input, strict=False)

    def connection(self, connection: Connection) -> None:
        if connection.topic in {r.summary.output_topic for r in self.runs.values() if r.output_handle is not None}:
            raise _taken(connection.topic)
        self.seen_topics.setdefault(connection.topic, connection)
        self.handles[connection.id] = self.writer.add_connection(connection, connection.topic)
        if _selected(connection, self.options):
            run = self.runs.get(connection.topic)
            if run is None:
                run = self.runs[connection.topic] = _new_run(connection, self.options)
                if not self.options.replace:
                    if run.summary.output_topic in self.seen_topics:
                        raise _taken(run.summary.output_topic)
                    run.output_handle = self.writer.add_connection(connection, run.summary.output_topic)
            self.scan_runs[connection.id] = run

    def message(self, message: RawMessage) -> None:
        self.summary.messages_in += 1
        if self.scan(message) and self.options.replace:
            return  # its filtered version takes its place
        self.writer.write(
            self.handles[message.connection.id], message.log_time, message.publish_time, message.data, message.sequence
        )
        self.summary.messages_written += 1

    def scan(self, message: RawMessage) -> bool:
        """Queue a message of a selected scan topic for filtering; False if it is not one (or undecodable)."""
        run = self.scan_runs.get(message.connection.id)
        if run is None:
            return False
        run.summary.scans_in += 1
        try:
            layout = layout_of(message.data, message.connection.encoding)
        except CodecError:
            run.summary.scans_undecodable += 1  # copied as it is, never filtered
            return False
        run.add(message, layout, self.emit)
        return True

    def chunk(self, chunk: Chunk) -> None:
        """Copy a chunk whole where the writer can, taking out only its scans; else message by message."""
        scan_ids = chunk.channel_ids & self.scan_runs.keys()
        copied = not (self.options.replace and scan_ids) and self.writer.copy_chunk(chunk)
        if copied:
            self.summary.messages_in += chunk.message_count
            self.summary.messages_written += chunk.message_count
        try:
            for message in chunk.messages_of(scan_ids) if copied else chunk.messages():
                if copied:
                    self.scan(message)
                else:
                    self.message(message)
        except DamagedInputError as err:
            if copied:
                fate = f"its {chunk.message_count} messages were copied as they are, its scans not all filtered"
            else:
                fate = "the messages after the damage could not be read"
            self.damage.note(str(err), fate, lost=True)

    def emit(self, messages: list[RawMessage], payloads: np.ndarray) -> None:
        """Write filtered scans (on the filtered topic, or with --replace on their own connections)."""
        first = messages[0].connection.id
        if self.options.replace and any(m.connection.id != first for m in messages):
            for message, payload in zip(messages, payloads, strict=True):
                self.emit([message], payload[None])
            return
        handle = self.handles[first] if self.options.replace else self.scan_runs[first].output_handle
        self.writer.write_block(handle, messages, payloads)
        self.summary.messages_written += len(messages)

    def finish(self) -> RunSummary:
        for run in self.runs.values():
            run.flush(self.emit)
        _check_selection(self.options, self.seen_topics)
        self.summary.topics = [run.summary for run in self.runs.values()]
        self.summary.damage = list(self.damage.notes)
        self.summary.data_lost = self.damage.lost
        return self.summary


def _selected(connection: Connection, options: FilterOptions) -> bool:
    """--topic topics and topics with a chain of their own; without --topic, with a default chain: all scans."""
    if not connection.is_laserscan:
        return False
    per_topic = {t for t in options.chains if t is not None}
    if not options.topics and None in options.chains:
        return True
    return connection.topic in per_topic or connection.topic in options.topics


def _new_run(connection: Connection, options: FilterOptions) -> _TopicRun:
    topic = connection.topic
    config = options.chains.get(topic) or options.chains.get(None)
    if config is None:
        raise ScanbatchError(f"no chain for topic {topic}: give --chain FILE or --chain {topic}=FILE")
    output_topic = topic if options.replace else options.output_topics.get(topic, f"{topic}_filtered")
    chain = FilterChain(config, options.disabled, options.compat)
    if options.recorders is not None:  # plot/report: per-scan counts of each filter
        options.recorders[topic] = chain.record()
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
