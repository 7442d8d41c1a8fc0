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
from scanbatch.scan import ScanBatch
from scanbatch.tf.gate import DEFAULT_WAIT_NS, TfGate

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
    # tf: frame-aware filters and clouds (see scanbatch/tf/); a chain that needs no transforms ignores these
    tf_topics: tuple[str, ...] = ("/tf",)
    tf_static_topics: tuple[str, ...] = ("/tf_static",)
    tf_required: tuple[str, ...] = ()  # TF topics the user named, which must exist
    static_transforms: tuple = ()  # scanbatch.tf.messages.TransformRecord from --static-transform
    tf_wait_ns: int = DEFAULT_WAIT_NS  # log time a scan waits for its transforms
    cloud_topics: dict[str | None, str] = field(default_factory=dict)  # scan topic (None: any) -> cloud topic
    cloud_frame: str | None = None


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
    cloud_topic: str | None = None  # tf: --cloud-topic
    clouds_out: int = 0
    clouds_failed: int = 0  # filtered scans without a cloud: no transform into the cloud frame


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
    transforms: dict[str, Any] = field(default_factory=dict)  # tf: TF messages read, refused, failed lookups


class _TopicRun:
    """One scan topic: its chain, its output connection(s), and the run of scans waiting for a batch."""

    def __init__(self, topic: str, output_topic: str, chain: FilterChain, chain_name: str, batch_size: int) -> None:
        self.chain = chain
        self.batch_size = batch_size
        self.summary = TopicSummary(topic, output_topic, chain_name, filters=chain.stats)
        self.output_handle: Any = None  # the filtered topic's connection (not with --replace)
        self.pending: list[tuple[RawMessage, Layout]] = []
        # tf: set (by _new_run) when the chain or the cloud output looks transforms up
        self.gate: TfGate | None = None  # holds scans back until the recording's transforms can answer
        self.context = FilterContext()
        self.cloud: tuple[str, Any] | None = None  # (cloud frame, cloud connection) with --cloud-topic

    def add(self, message: RawMessage, layout: Layout, emit: Callable[..., None]) -> None:
        """Queue a scan; a scan of another beam count (or byte order) first flushes the run before it."""
        if self.gate is not None:  # tf: held until its transforms are in (see release)
            self.pending.append((message, layout))
            self.gate.admit(message.data, layout, message.log_time)
            self.release(message.log_time, emit)
            return
        if self.pending and _batch_key(self.pending[-1][1]) != _batch_key(layout):
            self.flush(emit)
        self.pending.append((message, layout))
        if len(self.pending) >= self.batch_size:
            self.flush(emit)

    def release(self, now_ns: int, emit: Callable[..., None], final: bool = False) -> None:
        """tf: filter the oldest held scans the transforms can answer for (or that waited long enough)."""
        assert self.gate is not None
        ready = len(self.pending) if final else self.gate.advance(now_ns)
        if final or self.gate.urgent or ready >= self.batch_size:
            self.flush(emit, ready)

    def flush(self, emit: Callable[..., None], count: int | None = None) -> None:
        """Filter the pending run (its first ``count`` scans) and emit one payload per scan that passed."""
        take = self.pending if count is None else self.pending[:count]
        self.pending = [] if count is None else self.pending[count:]
        if self.gate is not None:
            self.gate.taken(len(take))
        start = 0
        for end in range(1, len(take) + 1):  # held (tf) scans may mix beam counts: one batch per run of equals
            if (
                end == len(take)
                or end - start == self.batch_size
                or _batch_key(take[end][1]) != _batch_key(take[start][1])
            ):
                self._filter(take[start:end], emit)
                start = end

    def _filter(self, take: list[tuple[RawMessage, Layout]], emit: Callable[..., None]) -> None:
        messages = [m for m, _ in take]
        layouts = [layout for _, layout in take]
        batch = decode_scans([m.data for m in messages], layouts)
        out = self.chain.update(batch, self.context)
        self.summary.scans_dropped += len(batch) - len(out)
        self.summary.scans_out += len(out)
        clouds = self._clouds(out, messages[0].connection.encoding) if self.cloud else [None] * len(out)
        for index, payload, cloud in zip(out.index.tolist(), encode_scans(out, layouts[0].variant), clouds):
            emit(messages[index], payload)
            if cloud is not None:  # tf: the scan's cloud, same log time, as scan_to_cloud_filter_chain
                emit(messages[index], cloud, self.cloud[1])

    def _clouds(self, out: ScanBatch, encoding: str) -> list[bytes | None]:
        """tf: the filtered scans as PointCloud2 in the cloud frame (None where the transform is missing)."""
        from scanbatch.filters.frame_aware import buffer_of, note_failures
        from scanbatch.tf.cloud import encode_clouds
        from scanbatch.tf.project import project

        frame = self.cloud[0]
        buffer = buffer_of(self.context)
        points = project(out, frame, buffer, self.chain.flavour)
        note_failures(buffer, f"cloud {self.summary.cloud_topic}", points)
        clouds = encode_clouds(out, points, frame, encoding)
        self.summary.clouds_out += sum(c is not None for c in clouds)
        self.summary.clouds_failed += sum(c is None for c in clouds)
        return clouds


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
    feed = _tf_feed(options)  # tf: None unless a chain or --cloud-topic needs transforms
    gated: list[_TopicRun] = []  # tf: the runs that hold scans back for their transforms

    def emit(message: RawMessage, payload: bytes, handle: Any = None) -> None:
        if handle is None:
            run = scan_connections[message.connection.id]
            handle = handles[message.connection.id] if options.replace else run.output_handle
        writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
        summary.messages_written += 1

    for record in reader.records():
        if isinstance(record, RawMessage):
            summary.messages_in += 1
            if feed is not None:  # tf: every TF message into the buffer, then release what it answers
                feed.add(record)
                for waiting in gated:
                    waiting.release(record.log_time, emit)
                feed.prune(r.gate for r in gated)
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
            if record.topic in {r.summary.cloud_topic for r in runs.values()}:  # tf
                raise _taken(record.topic)
            seen_topics.setdefault(record.topic, record)
            handles[record.id] = writer.add_connection(record, record.topic)
            if feed is not None:
                feed.watch(record)  # tf
            if _selected(record, options):
                run = runs.get(record.topic)
                if run is None:
                    run = runs[record.topic] = _new_run(record, options)
                    if not options.replace:
                        if run.summary.output_topic in seen_topics:
                            raise _taken(run.summary.output_topic)
                        run.output_handle = writer.add_connection(record, run.summary.output_topic)
                    if feed is not None:  # tf
                        _attach_tf(run, record, options, feed, writer, seen_topics, runs)
                        if run.gate is not None:
                            gated.append(run)
                scan_connections[record.id] = run
        elif isinstance(record, Extra):
            writer.copy_extra(record)
    for run in runs.values():
        if run.gate is not None:
            run.release(0, emit, final=True)  # tf: the end of input answers every held scan
        else:
            run.flush(emit)
    _check_selection(options, seen_topics)
    if feed is not None:
        feed.check()
        summary.transforms = feed.summary()
    summary.topics = [run.summary for run in runs.values()]
    summary.seconds = time.perf_counter() - started
    if progress:
        progress(summary.messages_in)
    return summary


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
    return _TopicRun(topic, output_topic, chain, config.source, options.batch_size)


def _tf_feed(options: FilterOptions) -> Any:
    """tf: the TF stream, when a chain looks transforms up or clouds are wanted; None (no cost) otherwise."""
    chains = [FilterChain(c, options.disabled, options.compat) for c in options.chains.values()]
    if options.cloud_frame is None and not any(f.tf_frames() for c in chains for f, _ in c.stages):
        return None
    from scanbatch.tf.feed import TfFeed  # loads scipy

    return TfFeed(options.tf_topics, options.tf_static_topics, options.static_transforms, options.tf_required)


def _attach_tf(
    run: _TopicRun,
    connection: Connection,
    options: FilterOptions,
    feed: Any,
    writer: Writer,
    seen: dict[str, Connection],
    runs: dict[str, _TopicRun],
) -> None:
    """tf: give a new run the transform buffer, a gate when it needs transforms, and its cloud output."""
    from scanbatch.tf.cloud import cloud_connection

    run.context = FilterContext(tf=feed.buffer)
    targets = [t for f, _ in run.chain.stages for t in f.tf_frames()]
    cloud_topic = options.cloud_topics.get(connection.topic, options.cloud_topics.get(None))
    if cloud_topic is not None and options.cloud_frame is not None:
        if None in options.cloud_topics and connection.topic not in options.cloud_topics and len(runs) > 1:
            raise ScanbatchError(
                f"--cloud-topic {cloud_topic} would take the clouds of several scan topics; "
                "give --cloud-topic SCAN_TOPIC=CLOUD_TOPIC for each"
            )
        if cloud_topic in seen or cloud_topic in {r.summary.output_topic for r in runs.values()}:
            raise _taken(cloud_topic)
        run.summary.cloud_topic = cloud_topic
        run.cloud = (options.cloud_frame, writer.add_connection(cloud_connection(connection, cloud_topic), cloud_topic))
        targets.append(options.cloud_frame)
    if targets:
        run.gate = TfGate(feed.buffer, tuple(dict.fromkeys(targets)), options.tf_wait_ns)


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
