"""The job: read a recording, filter its scans in batches, write them beside every original message.

``run_job`` owns its writer's use from the first record to the last: it closes the writer when the run is done
(or aborts it on any failure) and accounts for what the writer found damaged while copying. The transforms are the
tf stage's (scanbatch.job.tf_stage), the batches the batcher's (scanbatch.job.batching).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanbatch.chain.chain import FilterChain, chain_changed
from scanbatch.chain.record import ChainRecorder
from scanbatch.codec import CodecError, Layout, encode_groups, layout_of
from scanbatch.errors import DamagedInputError, RefusedDamageError, ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Chunk, Connection, DamageLog, Extra, RawMessage, Reader, Table, Writer, modern_laserscan
from scanbatch.job.batching import PENDING_BYTES, Batcher, Budget, Pending, decode_batch
from scanbatch.job.options import FilterOptions
from scanbatch.job.summary import RunSummary, TopicSummary
from scanbatch.job.tf_stage import Clouds, HeldScans, TfStage, with_versions
from scanbatch.job.topics import check_scan_topic, taken_error
from scanbatch.scan_definition import DefinitionError, Transcoder, transcoder_for

Progress = Callable[[int], None]  # messages read so far
_PROGRESS_EVERY = 1000


@dataclass
class JobResult:
    """What a run did (``summary``) and, with ``FilterOptions.record``, what each filter did to each scan."""

    summary: RunSummary
    records: dict[str, ChainRecorder] = field(default_factory=dict)  # scan topic -> its chain's per-scan counts


def run_job(
    reader: Reader,
    writer: Writer,
    options: FilterOptions,
    output: str,
    output_format: str,
    progress: Progress | None = None,
) -> JobResult:
    """Copy every record of ``reader`` to ``writer``, add the filtered scans, and finish ``writer`` (abort it if
    anything fails); return what was done."""
    summary = RunSummary(reader.info.path, output, reader.info.family, output_format)
    started = time.perf_counter()
    try:
        job = _Job(writer, options, summary, reader.damage)
        job.read(reader, progress)
        records = job.finish()
        writer.close()
    except BaseException:
        writer.abort()
        raise
    _account_writer_losses(writer, reader.damage, summary)
    summary.seconds = time.perf_counter() - started
    if progress:
        progress(summary.messages_in)
    return JobResult(summary, records)


def _account_writer_losses(writer: Writer, damage: DamageLog, summary: RunSummary) -> None:
    """Chunks the writer found damaged while copying them whole: left out of the output, so data lost."""
    for note, messages in writer.lost:
        note = note.removeprefix(f"{damage.path}: ")  # printed after the input's path, as every note is
        if damage.strict:
            raise RefusedDamageError(f"{damage.path}: {note} (refused: --strict)")
        summary.damage.append(note)
        summary.messages_written -= messages
        summary.data_lost = True


class _Output:
    """The job's side of the writer: the output connection of every input connection and filtered topic."""

    def __init__(self, writer: Writer, summary: RunSummary) -> None:
        self.writer = writer
        self.summary = summary
        self.copies: dict[int, Any] = {}  # input connection id -> its copy's handle
        self.filtered: dict[int, Any] = {}  # input connection id -> the handle of its filtered topic

    def add(self, like: Connection, topic: str) -> Any:
        return self.writer.add_connection(like, topic)

    def copy(self, message: RawMessage) -> None:
        """An original message, unchanged, on its own connection."""
        handle = self.copies[message.connection.id]
        self.writer.write(handle, message.log_time, message.publish_time, message.data, message.sequence)
        self.summary.messages_written += 1

    def scans(self, handles: dict[int, Any], messages: list[RawMessage], payloads: np.ndarray | list[bytes]) -> None:
        """Filtered scans with the times of the ``messages`` they stand for, on ``handles`` of their connections:
        a block per run of one connection, or one by one (scans written back in their own definition)."""
        if isinstance(payloads, list):
            for message, payload in zip(messages, payloads, strict=True):
                handle = handles[message.connection.id]
                self.writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
        else:
            start = 0
            for end in range(1, len(messages) + 1):
                if end == len(messages) or messages[end].connection.id != messages[start].connection.id:
                    handle = handles[messages[start].connection.id]
                    self.writer.write_block(handle, messages[start:end], payloads[start:end])
                    start = end
        self.summary.messages_written += len(messages)

    def each(self, handle: Any, messages: list[RawMessage], payloads: list[bytes]) -> None:
        """Payloads on one connection, one by one, with the times of ``messages`` (clouds)."""
        for message, payload in zip(messages, payloads, strict=True):
            self.writer.write(handle, message.log_time, message.publish_time, payload, message.sequence)
        self.summary.messages_written += len(messages)


class _Originals:
    """Scans of another LaserScan definition: filtered in the standard layout, written back in their own."""

    def __init__(self) -> None:
        self.kept: dict[int, tuple[bytes, Transcoder]] = {}  # id of a transcoded pending scan -> its original

    def standard(self, message: RawMessage, transcoder: Transcoder) -> RawMessage | None:
        """The scan in the standard layout (None if it does not decode), its original kept until written."""
        try:
            standard = message._replace(data=transcoder.to_standard(message.data))
        except ValueError:
            return None
        self.kept[id(standard)] = (message.data, transcoder)
        return standard

    def restore(self, messages: list[RawMessage], payloads: np.ndarray) -> np.ndarray | list[bytes]:
        """Filtered payloads, those of transcoded scans back in their recording's definition."""
        if not self.kept:
            return payloads
        out = []
        for message, payload in zip(messages, payloads, strict=True):
            original = self.kept.get(id(message))
            data = payload.tobytes()
            out.append(data if original is None else original[1].from_standard(original[0], data))
        return out

    def forget(self, messages: list[RawMessage]) -> None:
        for message in messages if self.kept else ():
            self.kept.pop(id(message), None)


class _TopicRun:
    """One scan topic: its chain, its batches, and where its filtered scans go."""

    def __init__(self, chain: FilterChain, summary: TopicSummary, batcher: Batcher, output: _Output) -> None:
        self.chain = chain
        self.summary = summary
        self.batcher = batcher
        self.output = output
        self.handles = output.filtered  # with --replace, the scan connections' own copies
        self.context = FilterContext()
        self.held: HeldScans | None = None  # the tf stage's, when the chain or the clouds look transforms up
        self.clouds: Clouds | None = None
        self.originals = _Originals()
        self.wrote_filtered = False  # some connection of it has a filtered topic in the output

    def add(self, message: RawMessage, layout: Layout) -> None:
        if self.held is not None:
            self.held.add(message, layout)
            return
        for batch in self.batcher.add(message, layout):
            self.filter(batch)

    def flush(self) -> None:
        """Filter every scan still waiting (the end of the input answers the held ones too)."""
        if self.held is not None:
            self.held.release(0, final=True)
        elif batch := self.batcher.take():
            self.filter(batch)

    def filter(self, scans: list[Pending], versions: np.ndarray | None = None) -> None:
        """Run a batch through the chain and write one payload per scan that passed (and its cloud)."""
        messages = [message for message, _ in scans]
        batch = decode_batch(scans)
        context = with_versions(self.context, versions)
        runs = self.chain.runs(batch, context)  # several when a filter changed beam counts unevenly
        passed = sum(len(out) for out in runs)
        summary = self.summary
        summary.scans_dropped += len(batch) - passed
        summary.scans_out += passed
        summary.beams_in += len(batch) * batch.beams
        summary.beams_dropped += (len(batch) - passed) * batch.beams
        for out in runs:
            summary.beams_changed += chain_changed(batch, out)
            chosen = [messages[i] for i in out.index.tolist()]
            clouds = self.clouds.encode(out, messages[0].connection.encoding, context) if self.clouds else None
            for rows, payloads in encode_groups(out, scans[0][1].variant):
                group = [chosen[i] for i in rows.tolist()]
                self.output.scans(self.handles, group, self.originals.restore(group, payloads))
            if self.clouds is not None and clouds is not None:  # each scan's cloud, as scan_to_cloud_filter_chain
                kept = [(message, cloud) for message, cloud in zip(chosen, clouds, strict=True) if cloud is not None]
                self.output.each(self.clouds.handle, [m for m, _ in kept], [c for _, c in kept])
        self.originals.forget(messages)


class _Job:
    """The state of one run: the output, one _TopicRun per scan topic, the transforms."""

    def __init__(self, writer: Writer, options: FilterOptions, summary: RunSummary, damage: DamageLog) -> None:
        self.writer = writer
        self.options = options
        self.summary = summary
        self.damage = damage  # the reader's: damage found while copying goes with what it found reading
        self.output = _Output(writer, summary)
        self.runs: dict[str, _TopicRun] = {}  # scan topic -> its run
        self.scan_runs: dict[int, _TopicRun] = {}  # input connection id -> its topic's run
        self.seen: dict[str, Connection] = {}  # topic -> its first connection
        self.transcoders: dict[int, Transcoder] = {}  # scan connections of another LaserScan definition
        self.budget = Budget()  # payload bytes waiting in the batches of every topic
        self.tf = TfStage.create(options.tf, options.chains)
        self.records: dict[str, ChainRecorder] = {}

    def read(self, reader: Reader, progress: Progress | None) -> None:
        selection_checked = False
        reported = 0
        for record in reader.records():
            if isinstance(record, Connection):
                self.connection(record)
                continue
            if reader.info.connections_first and not selection_checked:  # a typo in --topic fails before any work
                self.check_selection()
                selection_checked = True
            if isinstance(record, RawMessage):
                self.message(record)
            elif isinstance(record, Extra):
                self.extra(record)
            else:
                self.chunk(record)
            if progress and self.summary.messages_in >= reported + _PROGRESS_EVERY:
                reported = self.summary.messages_in
                progress(reported)

    def _outputs(self) -> set[str]:
        """The topics this run writes besides the originals."""
        filtered = {run.summary.output_topic for run in self.runs.values() if run.wrote_filtered}
        return filtered | (self.tf.cloud_topics if self.tf is not None else set())

    def connection(self, connection: Connection) -> None:
        if connection.topic in self._outputs():
            raise taken_error(connection.topic)
        self.seen.setdefault(connection.topic, connection)
        self.output.copies[connection.id] = self.output.add(connection, connection.topic)
        self._note_unkept(connection)
        if self.tf is not None:
            self.tf.watch(connection)
        if not self.options.selects(connection):
            return
        try:
            transcoder = transcoder_for(connection)  # decided once per connection, never per scan
        except DefinitionError as err:
            self.damage.note(str(err), "its scans are copied, not filtered", lost=False)
            return
        run = self.runs.get(connection.topic)
        new = run is None
        if run is None:
            run = self._new_run(connection)
        if not self.options.replace:  # like its source connection (the writer merges alike ones)
            like = modern_laserscan(connection)  # a 2010 bag's definition, which modern readers cannot read
            self.output.filtered[connection.id] = self.output.add(like, run.summary.output_topic)
            run.wrote_filtered = True
        if new and self.tf is not None:
            in_use = self.seen.keys() | {r.summary.output_topic for r in self.runs.values()}
            run.context, run.held, run.clouds = self.tf.attach(run, connection, self.output.add, in_use)
        if transcoder is not None:
            self.transcoders[connection.id] = transcoder
        self.scan_runs[connection.id] = run

    def _new_run(self, connection: Connection) -> _TopicRun:
        topic = connection.topic
        options = self.options
        chain = options.chains.take(topic)
        output_topic = options.output_topic(topic)
        if not options.replace and output_topic in self.seen:
            raise taken_error(output_topic)
        summary = TopicSummary(topic, output_topic, chain.config.source, filters=chain.stats)
        batcher = Batcher(options.batch_size, chain.widest, self.budget)
        run = self.runs[topic] = _TopicRun(chain, summary, batcher, self.output)
        if options.replace:
            run.handles = self.output.copies
        if options.record:
            self.records[topic] = chain.record()
        return run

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
                f"{extra.kind} {extra.name!r} was not copied: {why}",
                "write MCAP or a ROS 2 bag in mcap storage to keep it",
                lost=False,
            )

    def message(self, message: RawMessage) -> None:
        self.summary.messages_in += 1
        if self.tf is not None:
            self.tf.message(message)
        if self.scan(message) and self.options.replace:
            return  # its filtered version takes its place
        self.output.copy(message)

    def scan(self, message: RawMessage) -> bool:
        """Queue a message of a selected scan topic for filtering; False if it is not one (or undecodable)."""
        run = self.scan_runs.get(message.connection.id)
        if run is None:
            return False
        run.summary.scans_in += 1
        standard: RawMessage | None = message
        if self.transcoders and (transcoder := self.transcoders.get(message.connection.id)) is not None:
            standard = run.originals.standard(message, transcoder)  # another LaserScan definition: read by its own
        try:
            if standard is None:
                raise CodecError("does not decode as its recorded definition")
            layout = layout_of(standard.data, standard.connection.encoding)
        except CodecError:
            run.summary.scans_undecodable += 1  # copied as it is, never filtered
            return False
        run.add(standard, layout)
        if self.budget.bytes > PENDING_BYTES:  # many topics, each with a batch filling up: filter them now
            for other in self.runs.values():
                if other.held is None and other.batcher.pending:
                    other.flush()
        return True

    def chunk(self, chunk: Chunk | Table) -> None:
        """Copy a chunk (or a table) whole where the writer can, taking out only its scans; else message by message.

        A chunk holding scans is read first (decompressed and checked), so a damaged one is left out rather
        than copied into an output other tools would refuse; the writer checks the ones it copies unread. A
        table is never held: its scans are read out of it once it is copied.
        """
        wanted = chunk.channel_ids & self.scan_runs.keys()
        if self.tf is not None:
            wanted |= chunk.channel_ids & self.tf.connection_ids
        try:
            taken = list(chunk.messages_of(wanted)) if wanted and isinstance(chunk, Chunk) else None
            copied = not (self.options.replace and wanted & self.scan_runs.keys()) and (
                self.writer.copy_chunk(chunk) if isinstance(chunk, Chunk) else self.writer.copy_table(chunk)
            )
            if not copied:
                messages = chunk.messages()
                if isinstance(chunk, Chunk):
                    chunk.release()  # the messages are copies: the decompressed content can go
                for message in messages:
                    self.message(message)
                return
            self.summary.messages_in += chunk.message_count
            self.summary.messages_written += chunk.message_count
            for message in taken if taken is not None else chunk.messages_of(wanted):
                if self.tf is not None:
                    self.tf.message(message)
                self.scan(message)
        except DamagedInputError as err:
            self.damage.note(str(err), f"its {chunk.message_count} messages could not be read", lost=True)

    def check_selection(self) -> None:
        """Every topic the user named must exist and hold LaserScans, and a renamed one must be filtered."""
        for topic in self.options.named_topics:
            check_scan_topic(topic, self.seen)
        for topic, target in self.options.output_topics.items():
            if not self.options.selects(self.seen[topic]):
                chosen = ", ".join(self.options.topics) or "the topics with a chain of their own"
                raise ScanbatchError(
                    f"--output-topic {topic}={target}: {topic} is not filtered (--topic selects {chosen})"
                )

    def finish(self) -> dict[str, ChainRecorder]:
        for run in self.runs.values():
            run.flush()
        self.check_selection()
        if self.tf is not None:
            self.tf.finish(self.summary)
        self.summary.topics = [run.summary for run in self.runs.values()]
        self.summary.damage = list(self.damage.notes)
        self.summary.data_lost = self.damage.lost
        return self.records
