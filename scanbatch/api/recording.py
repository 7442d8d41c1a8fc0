"""Reading recordings from Python: ``scanbatch.open(path)`` (``open_recording``) gives a Recording, whose scans
come as batches."""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING

from scanbatch.codec import CodecError
from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io import (
    DEFAULT_MAX_CHUNK,
    Chunk,
    Connection,
    Extra,
    RawMessage,
    Reader,
    Record,
    Table,
    detect_input,
    open_reader,
    reads_once,
)
from scanbatch.job.batching import Batcher, Layouts, decode_batch
from scanbatch.job.options import DEFAULT_BATCH_SIZE
from scanbatch.job.topics import check_scan_topic
from scanbatch.scan import ScanBatch
from scanbatch.scan_definition import DefinitionError, Transcoder, transcoder_for

if TYPE_CHECKING:
    from scanbatch.tf.buffer import TransformBuffer

_Wanted = Callable[[Connection], bool]  # which connections' messages a pass takes


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording: its message type and encoding, and what its summary says of it."""

    topic: str
    type: str  # as the recording names it: sensor_msgs/msg/LaserScan, sensor_msgs/LaserScan, ...
    encoding: str  # cdr, ros1, ...
    count: int  # messages
    start_ns: int | None  # log time of its first and last message (None: no message)
    end_ns: int | None
    is_laserscan: bool


class Recording:
    """An MCAP file, a ROS1 bag or a ROS 2 bag, open for reading (``scanbatch.open``; a context manager).

    Each ``scans`` or ``transforms`` call reads the recording anew (taking only the topics it needs out of each
    chunk); ``topics`` comes from the recording's summary where it keeps one, else from one pass over it.
    """

    def __init__(self, path: str | os.PathLike[str], *, strict: bool = False, max_chunk_size: int = DEFAULT_MAX_CHUNK):
        self.path = os.fspath(path)
        if reads_once(self.path):
            raise ScanbatchError(f"{self.path}: a stream can be read only once; open a file or a ROS 2 bag folder")
        self.format, _ = detect_input(self.path)  # mcap, rosbag1 or rosbag2: from its bytes, not its name
        self.strict = strict
        self.max_chunk_size = max_chunk_size
        self.damage: list[str] = []  # what the passes so far found damaged, and what became of it
        self._topics: dict[str, TopicInfo] | None = None
        self._connections: dict[str, Connection] = {}
        self._closed = False

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Nothing stays open between passes; after ``close`` the recording is not read again."""
        self._closed = True

    def __repr__(self) -> str:
        return f"<scanbatch.Recording {self.path!r} ({self.format})>"

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Every topic, by name: its type, encoding and message count."""
        if self._topics is None:
            self._topics = self._read_topics()
        return self._topics

    @property
    def scan_topics(self) -> list[str]:
        """The sensor_msgs/LaserScan topics."""
        return [name for name, topic in self.topics.items() if topic.is_laserscan]

    def scans(self, topic: str | None = None, batch_size: int = DEFAULT_BATCH_SIZE) -> Iterator[ScanBatch]:
        """The scans of ``topic`` (default: the recording's only LaserScan topic) as batches, in the order the
        recording holds them (log-time order for recordings written live).

        A batch holds up to ``batch_size`` scans of one beam count and intensities count (a scan of another
        starts the next batch; very wide scans make smaller batches, to bound memory). Each batch's
        ``log_times_ns`` are the scans' log times. A scan that is no well-formed LaserScan is left out and
        counted in ``damage``.
        """
        for _, batch in self.batches([self._scan_topic(topic)], batch_size):
            yield batch

    def batches(
        self, topics: Collection[str] | None = None, batch_size: int = DEFAULT_BATCH_SIZE
    ) -> Iterator[tuple[str, ScanBatch]]:
        """The scans of several topics (default: every LaserScan topic) in one pass, as (topic, batch) pairs:
        each topic's batches as ``scans`` gives them, in the order their last scan comes in the recording."""
        if batch_size < 1:
            raise ScanbatchError(f"batch_size {batch_size}: give at least 1")
        wanted = [self._scan_topic(t) for t in topics] if topics is not None else self.scan_topics
        batchers = {topic: Batcher(batch_size) for topic in wanted}
        layouts = Layouts()
        undecodable: dict[str, int] = {}
        for message in self._messages(lambda c: c.topic in batchers, _Standard()):
            topic = message.connection.topic
            try:
                layout = layouts.of(message.data, message.connection.encoding)
            except CodecError:
                undecodable[topic] = undecodable.get(topic, 0) + 1
                continue
            if done := batchers[topic].add(message, layout):
                for scans in done:
                    yield topic, decode_batch(scans)
        for topic, batcher in batchers.items():
            if scans := batcher.take():
                yield topic, decode_batch(scans)
        for topic, count in undecodable.items():
            self.damage.append(f"{topic}: {count} messages are no well-formed LaserScan; left out")

    def transforms(self, until_ns: int | None = None) -> TransformBuffer:
        """The recording's transforms (/tf and /tf_static), for ``Chain.apply``; ``until_ns``: only those logged
        up to that log time."""
        from scanbatch.job.tf_stage import tf_feed

        feed = tf_feed()

        def wanted(connection: Connection) -> bool:
            feed.watch(connection)  # a TF topic of another type is refused here
            return connection.id in feed.connection_ids

        for message in self._messages(wanted):
            if until_ns is not None and message.log_time > until_ns:
                break
            feed.add(message)
        return feed.buffer

    # -- reading ------------------------------------------------------------------------------------------

    def _open(self) -> Reader:
        if self._closed:
            raise ScanbatchError(f"{self.path}: the recording is closed")
        return open_reader(self.path, self.strict, self.max_chunk_size)

    def _messages(self, wanted: _Wanted, standard: _Standard | None = None) -> Iterator[RawMessage]:
        """The messages of the connections ``wanted`` accepts, in file order (chunks read through their index,
        each decompressed on a thread while the messages of the one before are taken)."""
        reader = self._open()
        try:
            ids: set[int] = set()
            for record in _read_ahead(reader.records(), ids):
                if isinstance(record, Connection):
                    if wanted(record) and (standard is None or standard.add(record, reader)):
                        ids.add(record.id)
                elif isinstance(record, RawMessage):
                    if record.connection.id in ids:
                        yield standard.convert(record) if standard else record
                elif isinstance(record, Chunk | Table) and (chosen := record.channel_ids & ids):
                    try:
                        messages = list(record.messages_of(chosen))
                    except DamagedInputError as err:
                        note = f"its {record.message_count} messages could not be read"
                        reader.damage.note(str(err), note, lost=True)
                        continue
                    if isinstance(record, Chunk):
                        record.release()  # the messages are copies
                    if standard is not None and standard.transcoders:
                        messages = [standard.convert(message) for message in messages]
                    yield from messages
        finally:
            self.damage.extend(note for note in reader.damage.notes if note not in self.damage)
            reader.close()

    def _scan_topic(self, topic: str | None) -> str:
        if topic is None:
            scans = self.scan_topics
            if len(scans) != 1:
                listed = ", ".join(sorted(scans)) or "none"
                raise ScanbatchError(f"{self.path}: name the scan topic (LaserScan topics: {listed})")
            return scans[0]
        self.topics  # noqa: B018 (reads the connections)
        check_scan_topic(topic, self._connections)
        return topic

    def _read_topics(self) -> dict[str, TopicInfo]:
        reader = self._open()
        try:
            found = reader.summary()
            if found is not None:
                counts, connections = found.counts, found.connections
                spans = {t: (c.messages, c.first_ns, c.last_ns) for t, c in counts.items()}
            else:  # no summary: count every message
                reader.close()
                reader = self._open()
                connections, spans = _count(reader)
        finally:
            reader.close()
        for connection in connections:
            self._connections.setdefault(connection.topic, connection)
        return {
            topic: TopicInfo(topic, c.msgtype, c.encoding, *spans.get(topic, (0, None, None)), c.is_laserscan)
            for topic, c in sorted(self._connections.items())
        }


class _Standard:
    """Scans of another LaserScan definition than the standard one, read by their own (see scan_definition)."""

    def __init__(self) -> None:
        self.transcoders: dict[int, Transcoder] = {}

    def add(self, connection: Connection, reader: Reader) -> bool:
        """Whether the connection's scans can be read (False: its definition cannot be, said in damage)."""
        try:
            transcoder = transcoder_for(connection)
        except DefinitionError as err:
            reader.damage.note(str(err), "its scans are left out", lost=False)
            return False
        if transcoder is not None:
            self.transcoders[connection.id] = transcoder
        return True

    def convert(self, message: RawMessage) -> RawMessage:
        transcoder = self.transcoders.get(message.connection.id) if self.transcoders else None
        if transcoder is None:
            return message
        try:
            return message._replace(data=transcoder.to_standard(message.data))
        except ValueError:
            return message._replace(data=b"")  # not decodable: layout_of refuses it


def _read_ahead(records: Iterator[Record], ids: set[int]) -> Iterator[Record]:
    """``records`` in order, each chunk that holds messages of ``ids`` decompressed and checked on a thread
    (zstd and zlib let go of the GIL) while the one before it is used: one chunk ahead at most."""
    from concurrent.futures import Future, ThreadPoolExecutor

    held: tuple[Chunk, Future[None]] | None = None
    with ThreadPoolExecutor(1, thread_name_prefix="scanbatch-read") as pool:
        for record in records:
            ahead = (
                (record, pool.submit(record.validate))
                if isinstance(record, Chunk) and record.channel_ids & ids
                else None
            )
            if held is not None:
                held[1].exception()  # done (a damaged chunk raises again where its messages are taken)
                yield held[0]
            held = ahead
            if ahead is None:
                yield record
        if held is not None:
            held[1].exception()
            yield held[0]


def _count(reader: Reader) -> tuple[list[Connection], dict[str, tuple[int, int | None, int | None]]]:
    """Every connection, and per topic its messages and first and last log times, from one full pass."""
    connections: list[Connection] = []
    spans: dict[str, tuple[int, int | None, int | None]] = {}

    def count(message: RawMessage) -> None:
        n, first, last = spans.get(message.connection.topic, (0, None, None))
        t = message.log_time
        spans[message.connection.topic] = (n + 1, t if first is None else min(first, t), max(last or t, t))

    for record in reader.records():
        if isinstance(record, Connection):
            connections.append(record)
        elif isinstance(record, RawMessage):
            count(record)
        elif not isinstance(record, Extra):  # a chunk
            try:
                for message in record.messages():
                    count(message)
            except DamagedInputError as err:
                reader.damage.note(str(err), f"its {record.message_count} messages are not counted", lost=True)
    return connections, spans


def open_recording(
    path: str | os.PathLike[str], *, strict: bool = False, max_chunk_size: int = DEFAULT_MAX_CHUNK
) -> Recording:
    """Open a recording: an MCAP file, a ROS1 bag, or a ROS 2 bag (its folder, or a storage file in it), told
    by its content. ``strict``: any damage is an error (RefusedDamageError) instead of a note in ``damage``;
    ``max_chunk_size``: the most a chunk may decompress to (``--max-chunk-size``)."""
    return Recording(path, strict=strict, max_chunk_size=max_chunk_size)
