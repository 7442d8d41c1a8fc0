"""What a recording holds: format, time span, and per topic its type, count, and (scans) beams and rate."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field

from scanbatch.codec import CodecError, layout_of
from scanbatch.errors import DamagedInputError
from scanbatch.io import Connection, Extra, RawMessage, Reader


@dataclass
class TopicInfo:
    topic: str
    type: str
    encoding: str
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    beams: list[int] = field(default_factory=list)  # scan topics: the beam counts seen, in ascending order
    rate_hz: float | None = None  # scan topics: mean message rate


@dataclass
class RecordingInfo:
    path: str
    format: str
    storage: str
    compression: str
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    topics: list[TopicInfo] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  # what the reader found damaged

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None or self.end_ns is None else (self.end_ns - self.start_ns) / 1e9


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
    """One pass over the recording (scan payloads are measured, not decoded)."""
    info = reader.info
    result = RecordingInfo(info.path, info.family, info.storage, info.compression)
    topics: dict[str, TopicInfo] = {}
    beams: dict[str, set[int]] = {}
    for record in _messages_and_connections(reader):
        if isinstance(record, Connection):
            topics.setdefault(record.topic, TopicInfo(record.topic, record.msgtype, record.encoding))
        else:
            topic = topics[record.connection.topic]
            topic.messages += 1
            t = record.log_time
            topic.first_ns = t if topic.first_ns is None else min(topic.first_ns, t)
            topic.last_ns = t if topic.last_ns is None else max(topic.last_ns, t)
            if record.connection.is_laserscan:
                with contextlib.suppress(CodecError):  # a damaged scan still counts as a message
                    beams.setdefault(topic.topic, set()).add(layout_of(record.data, record.connection.encoding).beams)
    for topic in topics.values():
        topic.beams = sorted(beams.get(topic.topic, ()))
        if topic.beams and topic.messages > 1 and topic.last_ns != topic.first_ns:
            topic.rate_hz = (topic.messages - 1) / ((topic.last_ns - topic.first_ns) / 1e9)
        result.messages += topic.messages
    starts = [t.first_ns for t in topics.values() if t.first_ns is not None]
    ends = [t.last_ns for t in topics.values() if t.last_ns is not None]
    result.start_ns, result.end_ns = (min(starts), max(ends)) if starts else (None, None)
    result.topics = sorted(topics.values(), key=lambda t: t.topic)
    result.compression = info.compression  # an MCAP without chunk index: known once its chunks were read
    result.damage = list(reader.damage.notes)
    return result
