"""The job: read a recording, filter its scans in batches, write them beside every original message."""

from __future__ import annotations

import dataclasses
import difflib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanbatch.chain.chain import FilterChain, FilterStats, chain_changed
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.record import ChainRecorder
from scanbatch.codec import CDR_LE, ROS1, CodecError, Layout, decode_scans, encode_groups, layout_of
from scanbatch.convert import Converter
from scanbatch.convert.messages import Convert
from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Connection, Extra, RawMessage, Reader, Writer
from scanbatch.io.definitions import modern_laserscan
from scanbatch.io.recording import Chunk, DamageLog
from scanbatch.scan import ScanBatch
from scanbatch.scan_definition import DefinitionError, Transcoder, transcoder_for
from scanbatch.selection import TimeRange, TopicSelection
from scanbatch.selection.cut import ChunkPlan, Cut, CutSummary, Where
from scanbatch.tf.gate import DEFAULT_WAIT_NS, TfGate

DEFAULT_BATCH_SIZE = 256
# Memory (README, "Memory"): a batch's payloads and arrays stay near BATCH_BYTES whatever the beam count, and
# the scans waiting in every topic's batch together under PENDING_BYTES however many topics there are.
BATCH_BYTES = 8 << 20
PENDING_BYTES = 64 << 20


class _Held:
    """Payload bytes of the scans waiting in the batches of every topic (those waiting for transforms aside)."""

    bytes = 0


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
    recorders: dict[str, ChainRecorder] | None = None  # plot/report: given, filled with one per scan topic
    # what the output holds of the originals (see scanbatch.selection.cut)
    time_range: TimeRange = field(default_factory=TimeRange)  # --start/--end
    topic_selection: TopicSelection = field(default_factory=TopicSelection)  # --include/--exclude-topic-regex
    encoding: str | None = None  # the output's message encoding when every message must have it (bags, --encoding)
    skip_unconvertible: bool = False  # leave out what cannot be converted to ``encoding`` instead of refusing


@dataclass
class TopicSummary:
    topic: str
    output_topic: str
    chain: str
    scans_in: int = 0
    scans_out: int = 0
    scans_dropped: int = 0  # a filter failed them: no output message, as laser_filters publishes none
    scans_undecodable: int = 0  # not a well-formed LaserScan: copied, not filtered
    beams_in: int = 0  # beams of the scans the chain was given
    beams_changed: int = 0  # beams the whole chain changed or cut in the scans it output (see chain_changed)
    beams_dropped: int = 0  # beams of the scans it dropped
    filters: list[FilterStats] = field(default_factory=list)
    cloud_topic: str | None = None  # tf: --cloud-topic
    clouds_out: int = 0
    clouds_failed: int = 0  # filtered scans without a cloud: no transform into the cloud frame

    @property
    def changed_share(self) -> float:
        """The share of the beams in that did not come out as they went in: changed, cut, or dropped."""
        return (self.beams_changed + self.beams_dropped) / self.beams_in if self.beams_in else 0.0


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
    transforms: dict[str, Any] = field(default_factory=dict)  # tf: TF messages read, refused, failed lookups
    selection: CutSummary | None = None  # what --start/--end, the topic patterns and a conversion left out


# Writes filtered scans: the input messages they replace and one payload row per message (tf: or, with a
# connection handle, one payload per message on it: clouds).
Emit = Callable[..., None]


class _TopicRun:
    """One scan topic: its chain, its output connection(s), and the run of scans waiting for a batch."""

    def __init__(
        self, topic: str, output_topic: str, chain: FilterChain, chain_name: str, batch_size: int, held: _Held
    ) -> None:
        self.chain = chain
        self.batch_size = batch_size
        self.rows = batch_size  # scans in the batch being filled (fewer when they are large: see _rows)
        self._rows_of: dict[tuple[int, int, int], int] = {}
        self.held = held
        self.summary = TopicSummary(topic, output_topic, chain_name, filters=chain.stats)
        self.output_handle: Any = None  # the filtered topic's connection (not with --replace)
        self.pending: list[tuple[RawMessage, Layout]] = []
        # tf: set (by _attach_tf) when the chain or the cloud output looks transforms up
        self.gate: TfGate | None = None  # holds scans back until the recording's transforms can answer
        self.context = FilterContext()
        self.cloud: tuple[str, Any] | None = None  # (cloud frame, cloud connection) with --cloud-topic
        self.originals: dict[int, tuple[bytes, Transcoder]] = {}  # id of a transcoded pending scan -> its original
        self.convert: Convert | None = None  # converting to the other encoding: an original's conversion
        self.variant: str | None = None  # ... and the filtered scans' codec variant (ROS1 or CDR_LE)

    def add(self, message: RawMessage, layout: Layout, emit: Emit) -> None:
        """Queue a scan; a scan of another beam count (or byte order) first flushes the run before it."""
        if self.gate is not None:  # tf: held until its transforms are in (see release)
            self.pending.append((message, layout))
            self.gate.admit(message.data, layout, message.log_time)
            self.release(message.log_time, emit)
            return
        if self.pending and _batch_key(self.pending[-1][1]) != _batch_key(layout):
            self.flush(emit)
        self.pending.append((message, layout))
        self.held.bytes += len(message.data)
        if len(self.pending) == 1:
            self.rows = self._rows(layout, len(message.data))
        if len(self.pending) >= self.rows:
            self.flush(emit)

    def _rows(self, layout: Layout, size: int) -> int:
        """Scans per batch for this layout: --batch-size, or fewer so that the batch's payloads and the widest
        arrays the chain makes of them (binning may widen a scan) stay within BATCH_BYTES."""
        key = _batch_key(layout)
        rows = self._rows_of.get(key)
        if rows is None:
            per_scan = size + 8 * self.chain.widest(layout.beams, layout.n_intensities)
            rows = self._rows_of[key] = max(1, min(self.batch_size, BATCH_BYTES // per_scan))
        return rows

    def release(self, now_ns: int, emit: Emit, final: bool = False) -> None:
        """tf: filter the oldest held scans the transforms can answer for (or that waited long enough)."""
        assert self.gate is not None
        ready = len(self.pending) if final else self.gate.advance(now_ns)
        if final or self.gate.urgent or ready >= self.batch_size:
            self.flush(emit, ready)

    def flush(self, emit: Emit, count: int | None = None) -> None:
        """Filter the pending run (its first ``count`` scans) and emit one payload per scan that passed."""
        take = self.pending if count is None else self.pending[:count]
        self.pending = [] if count is None else self.pending[count:]
        if self.gate is None:  # one batch: add() flushes at a new layout and at the batch's size
            if take:
                self._filter(take, emit)
            return
        versions = self.gate.taken(len(take))  # tf: when each was released
        start, rows = 0, self._rows(take[0][1], len(take[0][0].data)) if take else 0
        for end in range(1, len(take) + 1):  # held (tf) scans may mix beam counts: one batch per run of equals
            if end == len(take) or end - start == rows or _batch_key(take[end][1]) != _batch_key(take[start][1]):
                self._filter(take[start:end], emit, versions[start:end])
                start = end
                if start < len(take):
                    rows = self._rows(take[start][1], len(take[start][0].data))

    def _filter(self, take: list[tuple[RawMessage, Layout]], emit: Emit, versions: np.ndarray | None = None) -> None:
        messages = [m for m, _ in take]
        layouts = [layout for _, layout in take]
        payloads = [m.data for m in messages]
        if self.gate is None:
            self.held.bytes -= sum(map(len, payloads))
        batch = decode_scans(payloads, layouts)
        context = self.context if versions is None else dataclasses.replace(self.context, tf_as_of=versions)
        runs = self.chain.runs(batch, context)  # several when a filter changed beam counts unevenly
        passed = sum(len(out) for out in runs)
        summary = self.summary
        summary.scans_dropped += len(batch) - passed
        summary.scans_out += passed
        summary.beams_in += len(batch) * batch.beams
        summary.beams_dropped += (len(batch) - passed) * batch.beams
        own = bool(self.originals)  # transcoded scans: written back in their own definition, then converted
        variant = self.variant if self.variant is not None and not own else layouts[0].variant
        cloud_encoding = messages[0].connection.encoding if self.variant is None else _encoding_of(self.variant)
        for out in runs:
            summary.beams_changed += chain_changed(batch, out)
            clouds = self._clouds(out, cloud_encoding, context) if self.cloud else None
            for rows, payloads in encode_groups(out, variant):
                chosen = [messages[i] for i in out.index[rows].tolist()]
                if own:
                    written = self._own_definitions(chosen, payloads)
                    emit(chosen, written if self.convert is None else [self.convert(p) for p in written])
                else:
                    emit(chosen, payloads)
            if clouds:  # tf: each scan's cloud, same log time, as scan_to_cloud_filter_chain
                kept = [(messages[i], c) for i, c in zip(out.index.tolist(), clouds) if c is not None]
                emit([m for m, _ in kept], [c for _, c in kept], self.cloud[1])
        for message in messages if self.originals else ():
            self.originals.pop(id(message), None)

    def transcoded(self, message: RawMessage, transcoder: Transcoder) -> RawMessage | None:
        """A scan of another LaserScan definition in the standard layout (None if it does not decode); its
        original is kept until it is filtered, to be written back in its own definition."""
        try:
            standard = message._replace(data=transcoder.to_standard(message.data))
        except ValueError:
            return None
        self.originals[id(standard)] = (message.data, transcoder)
        return standard

    def _own_definitions(self, messages: list[RawMessage], payloads: np.ndarray) -> list[bytes]:
        """Filtered payloads (standard layout), those of transcoded scans back in their recording's definition."""
        out = []
        for message, payload in zip(messages, payloads, strict=True):
            original = self.originals.get(id(message))
            data = payload.tobytes()
            out.append(data if original is None else original[1].from_standard(original[0], data))
        return out

    def _clouds(self, out: ScanBatch, encoding: str, context: FilterContext) -> list[bytes | None]:
        """tf: the filtered scans as PointCloud2 in the cloud frame (None where the transform is missing)."""
        from scanbatch.filters.kernels.frame_aware import as_of, buffer_of, note_failures
        from scanbatch.tf.cloud import encode_clouds
        from scanbatch.tf.project import project

        frame = self.cloud[0]
        buffer = buffer_of(context)
        points = project(out, frame, buffer, self.chain.flavour, as_of=as_of(context, out))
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
    summary = RunSummary(reader.info.path, output, reader.info.family, output_format)
    job = _FilterJob(writer, options, summary, reader.damage, output_format)
    job.cut.begin(reader.info.first_ns, reader.info.last_ns)  # a range outside an indexed recording: refused now
    started = time.perf_counter()
    selection_checked = False
    listed: list[Connection] = []  # the connections an index lists, taken together before the first message
    for record in reader.records():
        if isinstance(record, Connection):
            if reader.info.connections_first and not selection_checked:
                listed.append(record)
            else:
                job.connection(record)
                job.cut.check()  # a connection a stream defines late: refused at once
            continue
        if reader.info.connections_first and not selection_checked:  # a typo in --topic fails before any work
            job.connections(listed)
            _check_selection(options, job.seen_topics)
            selection_checked = True
        if isinstance(record, RawMessage):
            job.message(record)
        elif isinstance(record, Extra):
            job.extra(record)
        else:
            job.chunk(record)
        if progress and job.summary.messages_in >= job.reported + 1000:
            job.reported = job.summary.messages_in
            progress(job.reported)
    if listed and not selection_checked:  # connections and no message at all
        job.connections(listed)
    summary = job.finish()
    summary.seconds = time.perf_counter() - started
    if progress:
        progress(summary.messages_in)
    return summary


class _FilterJob:
    """The state of one run: output handles per input connection and one _TopicRun per scan topic."""

    def __init__(
        self, writer: Writer, options: FilterOptions, summary: RunSummary, damage: DamageLog, output_format: str
    ) -> None:
        self.writer = writer
        self.options = options
        self.summary = summary
        self.handles: dict[int, Any] = {}  # input connection id -> output handle
        self.filtered: dict[int, Any] = {}  # input connection id -> the handle of its filtered topic
        self.runs: dict[str, _TopicRun] = {}  # scan topic -> its run
        self.scan_runs: dict[int, _TopicRun] = {}  # input connection id -> its topic's run
        self.seen_topics: dict[str, Connection] = {}
        self.reported = 0
        self.damage = damage  # the reader's: damage found while copying goes with what it found reading
        self.feed = _tf_feed(options)  # tf: None unless a chain or --cloud-topic needs transforms
        self.gated: list[_TopicRun] = []  # tf: the runs that hold scans back for their transforms
        self.transcoders: dict[int, Transcoder] = {}  # scan connections of another LaserScan definition
        self.held = _Held()  # payload bytes waiting in the batches of every topic
        converter = Converter(options.encoding, output_format) if options.encoding else None
        self.cut = Cut(
            options.time_range,
            options.topic_selection,
            static_topics=options.tf_static_topics,
            converter=converter,
            skip_unconvertible=options.skip_unconvertible,
            tf_lag_ns=options.tf_wait_ns,
        )
        # no range, no topic patterns, every original so far copied as it is: the quick path of every message
        self.plain = not self.cut.trims and self.cut.topics.everything

    def connections(self, listed: list[Connection]) -> None:
        """The connections an index lists up front: routed together, refused together before any message."""
        self.cut.prepare(listed)
        for connection in listed:
            self.connection(connection)
        self.cut.check()

    def connection(self, connection: Connection) -> None:
        if connection.topic in {r.summary.output_topic for r in self.runs.values() if r.output_handle is not None}:
            raise _taken(connection.topic)
        if connection.topic in {r.summary.cloud_topic for r in self.runs.values()}:  # tf
            raise _taken(connection.topic)
        self.seen_topics.setdefault(connection.topic, connection)
        route = self.cut.route(connection)
        self.plain = self.plain and route.copied and route.convert is None
        if route.copied:
            self.handles[connection.id] = self.writer.add_connection(route.like, connection.topic)
            self._note_unkept(route.like)
        if self.feed is not None:
            self.feed.watch(connection)  # tf
        if _selected(connection, self.options):
            try:
                transcoder = transcoder_for(connection)  # decided once per connection, never per scan
            except DefinitionError as err:
                self.damage.note(str(err), "its scans are copied, not filtered", lost=False)
                return
            run = self.runs.get(connection.topic)
            new = run is None
            if new:
                run = self.runs[connection.topic] = _new_run(connection, self.options, self.held)
                if not self.options.replace and run.summary.output_topic in self.seen_topics:
                    raise _taken(run.summary.output_topic)
            if route.convert is not None:  # filtered scans in the output's encoding
                run.convert = route.convert
                run.variant = ROS1 if route.like.encoding == "ros1" else CDR_LE
            if self.options.replace and not route.copied:
                raise ScanbatchError(
                    f"--replace: {connection.topic} is left out of the output ({route.why_not}), so its filtered "
                    "scans have no place; drop --replace or keep the topic"
                )
            if not self.options.replace:  # like its source connection (the writer merges alike ones)
                like = modern_laserscan(route.like)  # a 2010 bag's definition, which modern readers cannot read
                self.filtered[connection.id] = self.writer.add_connection(like, run.summary.output_topic)
                run.output_handle = run.output_handle or self.filtered[connection.id]
            if new and self.feed is not None:  # tf
                _attach_tf(run, route.like, self.options, self.feed, self.writer, self.seen_topics, self.runs)
                if run.gate is not None:
                    self.gated.append(run)
            if transcoder is not None:
                self.transcoders[connection.id] = transcoder
            self.scan_runs[connection.id] = run

    def _note_unkept(self, connection: Connection) -> None:
        """A word for each connection metadata key the output has no place for."""
        kept = self.writer.kept_metadata
        unkept = [key for key in connection.metadata if kept is not None and key not in kept]
        if unkept:
            self.damage.note(
                f"{connection.topic}: its connection metadata {', '.join(unkept)} was not copied "
                "(the output format has no place for it)",
                "write MCAP to keep it",
                lost=False,
            )

    def extra(self, extra: Extra) -> None:
        """Copy an attachment or metadata record, or say that the output has no place for it."""
        why = self.writer.copy_extra(extra)
        if why is not None:
            self.damage.note(
                f"{extra.kind} {getattr(extra.native, 'name', '')!r} was not copied: {why}",
                "write MCAP or a ROS 2 bag in mcap storage to keep it",
                lost=False,
            )

    def transforms(self, message: RawMessage) -> None:
        """tf: release the held scans whose wait ended before this message, then take its transforms (if TF)."""
        for run in self.gated:
            run.release(message.log_time, self.emit)
        if self.feed.add(message):
            for run in self.gated:
                run.release(message.log_time, self.emit)
            self.feed.prune(r.gate for r in self.gated)

    def message(self, message: RawMessage) -> None:
        self.summary.messages_in += 1
        if self.plain:
            if self.feed is not None:
                self.transforms(message)  # tf
            if self.scan(message) and self.options.replace:
                return  # its filtered version takes its place
            self.writer.write(
                self.handles[message.connection.id],
                message.log_time,
                message.publish_time,
                message.data,
                message.sequence,
            )
            self.summary.messages_written += 1
            return
        self.chosen(message)

    def chosen(self, message: RawMessage) -> None:
        """A message of a run that cuts, leaves topics out or converts: what of it the output holds."""
        cut = self.cut
        where = cut.where(message.log_time) if cut.trims else Where.IN
        if where is not Where.IN:  # not filtered, not copied; transforms still read around the range
            if self.feed is not None and cut.feeds_tf(message.log_time):
                self.transforms(message)  # tf
            if where is Where.BEFORE:
                if (kept := cut.keep_before_start(message)) is not None:
                    self.original(kept)
            else:
                cut.leave_out(message)
            return
        if cut.before.holding:
            for kept in cut.release():  # the latched messages from before --start, ahead of the range
                self.original(kept)
        if self.feed is not None:
            self.transforms(message)  # tf
        if self.scan(message) and self.options.replace:
            return  # its filtered version takes its place
        if message.connection.id in self.handles:
            self.original(message)
        else:
            cut.leave_out(message)

    def original(self, message: RawMessage) -> None:
        """Write an original, converted where its route says so (one that does not convert is counted lost)."""
        data = self.cut.payload(message)
        if data is not None:
            handle = self.handles[message.connection.id]
            self.writer.write(handle, message.log_time, message.publish_time, data, message.sequence)
            self.summary.messages_written += 1

    def scan(self, message: RawMessage) -> bool:
        """Queue a message of a selected scan topic for filtering; False if it is not one (or undecodable)."""
        run = self.scan_runs.get(message.connection.id)
        if run is None:
            return False
        run.summary.scans_in += 1
        if self.transcoders and (transcoder := self.transcoders.get(message.connection.id)) is not None:
            message = run.transcoded(message, transcoder)  # another LaserScan definition: read from its own
        try:
            if message is None:
                raise CodecError("does not decode as its recorded definition")
            layout = layout_of(message.data, message.connection.encoding)
        except CodecError:
            run.summary.scans_undecodable += 1  # copied as it is, never filtered
            return False
        run.add(message, layout, self.emit)
        if self.held.bytes > PENDING_BYTES:  # many topics, each with a batch filling up: filter them now
            for other in self.runs.values():
                if other.gate is None and other.pending:
                    other.flush(self.emit)
        return True

    def chunk(self, chunk: Chunk) -> None:
        """Copy a chunk whole where the writer can, taking out only its scans; else message by message.

        A chunk holding scans is read first (decompressed and checked), so a damaged one is left out rather
        than copied into an output other tools would refuse; the writer checks the ones it copies unread.
        """
        if not self.plain and (span := chunk.span) is not None:
            transforms = self.feed.connection_ids if self.feed is not None else frozenset()
            plan, ids = self.cut.chunk_plan(span[0], span[1], chunk.channel_ids, transforms)
            if plan is not ChunkPlan.COPY:
                self._chunk_read(chunk, plan, ids)
                return
            self.cut.in_range(chunk.message_count)
            for kept in self.cut.release():  # the latched messages from before --start, ahead of the range
                self.original(kept)
        wanted = chunk.channel_ids & self.scan_runs.keys()
        if self.feed is not None:
            wanted |= chunk.channel_ids & self.feed.connection_ids  # tf
        try:
            taken = list(chunk.messages_of(wanted)) if wanted and chunk.bounded else None
            copied = not (self.options.replace and wanted & self.scan_runs.keys()) and self.writer.copy_chunk(chunk)
            if not copied:
                messages = chunk.messages()
                chunk.release()  # the messages are copies: the decompressed content can go
                for message in messages:
                    self.message(message)
                return
            self.summary.messages_in += chunk.message_count
            self.summary.messages_written += chunk.message_count
            for message in taken if taken is not None else chunk.messages_of(wanted):
                if self.feed is not None:
                    self.transforms(message)  # tf
                self.scan(message)
        except DamagedInputError as err:
            self.damage.note(str(err), f"its {chunk.message_count} messages could not be read", lost=True)

    def _chunk_read(self, chunk: Chunk, plan: ChunkPlan, ids: frozenset[int]) -> None:
        """A chunk at an edge of the range, outside it, or with topics left out or converted: read message by
        message (only ``ids``' messages; the others are left out unread)."""
        unread = {i: n for i, n in chunk.counts.items() if i not in ids}
        self.cut.skipped(unread)
        self.summary.messages_in += sum(unread.values())
        if plan is ChunkPlan.SKIP:
            return
        try:
            messages = chunk.messages() if ids == chunk.channel_ids else chunk.messages_of(ids)
            chunk.release()  # the messages are copies: the decompressed content can go
            for message in messages:
                self.message(message)
        except DamagedInputError as err:
            self.damage.note(str(err), f"its {chunk.message_count} messages could not be read", lost=True)

    def emit(self, messages: list[RawMessage], payloads: np.ndarray | list[bytes], handle: Any = None) -> None:
        """Write filtered scans (on the filtered topic, or with --replace on their own connections); with
        ``handle``, payloads of their log times one by one on that connection (tf: their clouds)."""
        if handle is not None:
            for message, payload in zip(messages, payloads, strict=True):
                self.writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
            self.summary.messages_written += len(messages)
            return
        handles = self.handles if self.options.replace else self.filtered
        if isinstance(payloads, list):  # scans written back in their recording's own definition, one by one
            for message, payload in zip(messages, payloads, strict=True):
                handle = handles[message.connection.id]
                self.writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
            self.summary.messages_written += len(messages)
            return
        start = 0
        for end in range(1, len(messages) + 1):  # one block per run of scans from one input connection
            if end == len(messages) or messages[end].connection.id != messages[start].connection.id:
                self.writer.write_block(
                    handles[messages[start].connection.id], messages[start:end], payloads[start:end]
                )
                start = end
        self.summary.messages_written += len(messages)

    def finish(self) -> RunSummary:
        for kept in self.cut.release():  # latched messages from before a --start that nothing followed
            self.original(kept)
        for run in self.runs.values():
            if run.gate is not None:
                run.release(0, self.emit, final=True)  # tf: the end of input answers every held scan
            else:
                run.flush(self.emit)
        _check_selection(self.options, self.seen_topics)
        if self.feed is not None:
            self.feed.check()
            self.summary.transforms = self.feed.summary()
        self.summary.topics = [run.summary for run in self.runs.values()]
        converted = self.cut.converter is not None and self.cut.converter.converted
        if not self.plain or converted:
            self.summary.selection = self.cut.finish()
        for topic, count in self.cut.losses():
            self.damage.note(
                f"{count} messages of {topic} do not decode as their recorded definition and cannot be converted",
                "they were left out",
                lost=True,
            )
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


def _new_run(connection: Connection, options: FilterOptions, held: _Held) -> _TopicRun:
    topic = connection.topic
    config = options.chains.get(topic) or options.chains.get(None)
    if config is None:
        raise ScanbatchError(f"no chain for topic {topic}: give --chain FILE or --chain {topic}=FILE")
    output_topic = topic if options.replace else options.output_topics.get(topic, f"{topic}_filtered")
    chain = FilterChain(config, options.disabled, options.compat)
    if options.recorders is not None:  # plot/report: per-scan counts of each filter
        options.recorders[topic] = chain.record()
    return _TopicRun(topic, output_topic, chain, config.source, options.batch_size, held)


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


def _encoding_of(variant: str) -> str:
    return "ros1" if variant == ROS1 else "cdr"


def _batch_key(layout: Layout) -> tuple[str, int, int]:
    """Scans batch together when they share byte order, beam count and intensities count."""
    return layout.variant, layout.beams, layout.n_intensities


def _taken(topic: str) -> ScanbatchError:
    return ScanbatchError(
        f"the input already has topic {topic}, where filtered scans would go; "
        "choose another name with --output-topic SRC=DST or use --replace"
    )


def _check_selection(options: FilterOptions, seen: dict[str, Connection]) -> None:
    """Every topic the user named must exist and hold LaserScans, and a renamed one must be filtered."""
    named = list(options.topics) + [t for t in options.chains if t is not None] + list(options.output_topics)
    for topic in dict.fromkeys(named):
        if topic not in seen:
            scans = sorted(t for t, c in seen.items() if c.is_laserscan)
            raise ScanbatchError(
                f"topic {topic} is not in the recording{did_you_mean(topic, scans)} "
                f"(LaserScan topics: {', '.join(scans) or 'none'})"
            )
        if not seen[topic].is_laserscan:
            kind = seen[topic].msgtype or "messages without a schema"
            raise ScanbatchError(f"topic {topic} holds {kind}, not sensor_msgs/LaserScan")
    for topic, target in options.output_topics.items():
        if not _selected(seen[topic], options):
            chosen = ", ".join(options.topics) or "the topics with a chain of their own"
            raise ScanbatchError(f"--output-topic {topic}={target}: {topic} is not filtered (--topic selects {chosen})")


def did_you_mean(word: str, choices: list[str]) -> str:
    """``; did you mean 'X'?`` for the closest of ``choices`` (a missing slash, a typo), or ''."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""
