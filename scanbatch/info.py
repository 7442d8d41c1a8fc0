"""What a recording holds: format, compression, time span, per topic its type, count and rate, and per scan
topic what a chain author needs (frame, angles, ranges, intensities).

Counts and times come from the recording's own summary where it has one (an MCAP summary, a ROS1 bag's
index, a ROS 2 bag's metadata and storage files), so only each scan topic's first message is read. A
recording without one (a stream, an unindexed bag) or ``full=True`` is read message by message; that pass
also lists every frame_id and beam count a scan topic has.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from scanbatch.codec import CodecError, decode_scans, frame_bytes, layout_of
from scanbatch.errors import DamagedInputError
from scanbatch.io import (
    DEFAULT_MAX_CHUNK,
    STDIO,
    Connection,
    Extra,
    RawMessage,
    Reader,
    SourceInfo,
    TopicCount,
    open_reader,
)
from scanbatch.scan_definition import DefinitionError, transcoder_for

_FRAME_AT = 16  # header.frame_id's bytes start here in ros1 and cdr LaserScans alike


@dataclass
class ScanShape:
    """A scan topic's first scan, as a chain author needs it."""

    frame_id: str
    beams: int
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    intensities: int  # how many (0: none)


@dataclass
class TopicInfo:
    topic: str
    type: str
    encoding: str
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    rate_hz: float | None = None  # scan topics: mean message rate
    first_scan: ScanShape | None = None  # scan topics
    frame_ids_seen: list[str] | None = None  # scan topics, when every message was read
    beam_counts_seen: list[int] | None = None  # likewise, ascending


@dataclass
class RecordingInfo:
    path: str
    format: str
    storage: str
    compression: str
    read: str = "summary"  # "summary" (counts from the recording's index) or "every message"
    size_bytes: int | None = None
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    topics: list[TopicInfo] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  # what the reader found damaged

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None or self.end_ns is None else (self.end_ns - self.start_ns) / 1e9


def inspect(path: str, full: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> tuple[RecordingInfo, bool]:
    """What the recording at ``path`` holds, and whether data could not be read (damage that lost some);
    ``max_chunk``: the most a chunk may decompress to (--max-chunk-size)."""
    if not full and path != STDIO:
        with open_reader(path, max_chunk=max_chunk) as reader:
            info = _from_summary(reader)
            if info is not None:
                info.damage = list(dict.fromkeys(reader.damage.notes))  # a chunk read twice is noted twice
                info.size_bytes = _size(Path(path))
                return info, reader.damage.lost
    with open_reader(path, max_chunk=max_chunk) as reader:  # anew: the summary's attempt may have read some
        info = inspect_recording(reader)
        info.size_bytes = _size(Path(path)) if path != STDIO else None
        return info, reader.damage.lost


def summary_of(path: str) -> RecordingInfo | None:
    """What the recording's summary alone says (no full pass); None for stdin or a recording without one."""
    if path == STDIO:
        return None
    with open_reader(path) as reader:
        info = _from_summary(reader)
    if info is not None:
        info.size_bytes = _size(Path(path))
    return info


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.iterdir() if p.is_file())
    return path.stat().st_size


# -- the whole recording, message by message -------------------------------------------------------------


def _messages_and_connections(reader: Reader) -> Iterator[Connection | RawMessage]:
    for record in reader.records():
        if isinstance(record, Connection | RawMessage):
            yield record
        elif not isinstance(record, Extra):
            try:
                yield from record.messages()  # a chunk
            except DamagedInputError as err:
                reader.damage.note(str(err), f"its {record.message_count} messages are not counted", lost=True)


def inspect_recording(reader: Reader) -> RecordingInfo:
    """One pass over the recording (scan payloads are measured, only each topic's first one decoded)."""
    info = reader.info
    result = RecordingInfo(info.path, info.family, info.storage, compression_words(info), read="every message")
    topics: dict[str, TopicInfo] = {}
    beams: dict[str, set[int]] = {}
    frames: dict[str, set[bytes]] = {}
    for record in _messages_and_connections(reader):
        if isinstance(record, Connection):
            topics.setdefault(record.topic, TopicInfo(record.topic, record.msgtype, record.encoding))
            continue
        topic = topics[record.connection.topic]
        topic.messages += 1
        t = record.log_time
        topic.first_ns = t if topic.first_ns is None else min(topic.first_ns, t)
        topic.last_ns = t if topic.last_ns is None else max(topic.last_ns, t)
        if record.connection.is_laserscan and (scan := _standard(record)) is not None:
            with contextlib.suppress(CodecError):  # a damaged scan still counts as a message
                layout = layout_of(scan.data, scan.connection.encoding)
                beams.setdefault(topic.topic, set()).add(layout.beams)
                frames.setdefault(topic.topic, set()).add(scan.data[_FRAME_AT : _FRAME_AT + layout.frame_len])
                if topic.first_scan is None:
                    topic.first_scan = _shape(scan)
    for topic in topics.values():
        if topic.topic in beams:
            topic.beam_counts_seen = sorted(beams[topic.topic])
            topic.frame_ids_seen = sorted(f.decode("utf-8", "replace") for f in frames[topic.topic])
    result.topics = sorted(topics.values(), key=lambda t: t.topic)
    result.compression = compression_words(info)  # an MCAP without chunk index: known once its chunks were read
    result.damage = list(reader.damage.notes)
    return _finish(result)


def _finish(result: RecordingInfo) -> RecordingInfo:
    """Totals, the span and the scan topics' rates from the topics' counts and times."""
    for topic in result.topics:
        first, last = topic.first_ns, topic.last_ns
        known = first is not None and last is not None and last != first
        if topic.first_scan is not None and topic.messages > 1 and known:
            topic.rate_hz = (topic.messages - 1) / ((last - first) / 1e9)  # type: ignore[operator]
    result.messages = sum(t.messages for t in result.topics)
    starts = [t.first_ns for t in result.topics if t.first_ns is not None]
    ends = [t.last_ns for t in result.topics if t.last_ns is not None]
    result.start_ns, result.end_ns = (min(starts), max(ends)) if starts else (None, None)
    return result


def _standard(message: RawMessage) -> RawMessage | None:
    """A scan in the standard LaserScan layout: as it is, or read from its recording's own definition (None
    when that definition cannot be read, or the scan does not decode by it)."""
    try:
        transcoder = transcoder_for(message.connection)  # cached by definition
        return message if transcoder is None else message._replace(data=transcoder.to_standard(message.data))
    except (DefinitionError, ValueError):
        return None


def _shape(message: RawMessage) -> ScanShape | None:
    """The first scan's frame, geometry and intensities (None when it is not a well-formed LaserScan); the scan
    in the standard layout (see ``_standard``)."""
    try:
        scan = decode_scans([message.data], [layout_of(message.data, message.connection.encoding)])
    except CodecError:
        return None
    return ScanShape(
        frame_id=frame_bytes(str(scan.frame_id[0])).decode("utf-8", "replace"),
        beams=scan.beams,
        angle_min=float(scan.angle_min[0]),
        angle_max=float(scan.angle_max[0]),
        angle_increment=float(scan.angle_increment[0]),
        range_min=float(scan.range_min[0]),
        range_max=float(scan.range_max[0]),
        intensities=int(scan.intensities.shape[1]),
    )


def compression_words(info: SourceInfo) -> str:
    """How the recording is compressed, in words: 'zstd chunks', 'uncompressed', 'zstd (rosbag2 message
    compression)', or for a ROS 2 bag in mcap storage the chunks of its (first) storage file."""
    if info.compression_mode:
        return f"{info.compression} (rosbag2 {info.compression_mode} compression)"
    if info.storage == "mcap":
        chunks = info.chunk_compression
        return f"{chunks} chunks in its mcap storage" if chunks else "uncompressed"
    return f"{info.compression} chunks" if info.compression else "uncompressed"


# -- from the recording's summary --------------------------------------------------------------------------


def _from_summary(reader: Reader) -> RecordingInfo | None:
    """The counts and times the recording's summary holds, plus each scan topic's first scan; None when it
    has no usable summary (then every message is read)."""
    found = reader.summary()
    if found is None:
        return None
    counts, connections, first_scan = found.counts, found.connections, found.first_message
    info = reader.info
    result = RecordingInfo(info.path, info.family, info.storage, compression_words(info))
    topics: dict[str, TopicInfo] = {}
    for connection in connections:
        topic = topics.setdefault(
            connection.topic, TopicInfo(connection.topic, connection.msgtype, connection.encoding)
        )
        if connection.is_laserscan and topic.first_scan is None:
            try:
                message = first_scan(connection.topic)
            except DamagedInputError:  # then every message is read, and the damage named
                return None
            message = _standard(message) if message is not None else None
            topic.first_scan = _shape(message) if message is not None else None
    for name, topic in topics.items():
        count = counts.get(name, TopicCount())
        topic.messages, topic.first_ns, topic.last_ns = count.messages, count.first_ns, count.last_ns
    result.topics = sorted(topics.values(), key=lambda t: t.topic)
    return _finish(result)


# -- for people and for CI ---------------------------------------------------------------------------------


def info_dict(info: RecordingInfo) -> dict:
    return dataclasses.asdict(info) | {"duration_s": info.duration_s}


def info_lines(info: RecordingInfo) -> list[str]:
    size = f", {info.size_bytes / 1e6:.1f} MB" if info.size_bytes is not None else ""
    storage = f", {info.storage} storage" if info.storage else ""
    lines = [f"{info.path}: {info.format}{storage}, {info.compression}{size}"]
    if info.start_ns is not None and info.end_ns is not None:
        read = " (read message by message)" if info.read != "summary" else ""
        lines.append(
            f"  {info.messages} messages, {info.duration_s:.3f} s "
            f"({info.start_ns / 1e9:.3f} .. {info.end_ns / 1e9:.3f}){read}"
        )
    for topic in info.topics:
        rate = f", {topic.rate_hz:.2f} Hz" if topic.rate_hz else ""
        lines.append(f"  {topic.topic}: {topic.type} [{topic.encoding}], {topic.messages} messages{rate}")
        if (scan := topic.first_scan) is not None:
            intensities = f"{scan.intensities} intensities" if scan.intensities else "no intensities"
            frame = scan.frame_id or "''"
            lines.append(
                f"    first scan: frame {frame}, {scan.beams} beams, "
                f"angle {scan.angle_min:.4f} .. {scan.angle_max:.4f} rad by {scan.angle_increment:.6f}, "
                f"range {scan.range_min:g} .. {scan.range_max:g} m, {intensities}"
            )
        if topic.beam_counts_seen is not None and topic.frame_ids_seen is not None:
            frames = ", ".join(f or "''" for f in topic.frame_ids_seen)
            lines.append(
                f"    every scan: frame_id {frames}; beam counts {', '.join(map(str, topic.beam_counts_seen))}"
            )
    return lines
