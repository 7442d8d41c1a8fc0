"""What the chains of a run follow in a recording besides its scans: the topics of their ``when`` conditions and,
with ``--replay-params``, the recorded parameter changes.

``Followed`` is shown every connection (``watch``: decides, once per connection, how its messages are read and
refuses a condition that cannot hold on it) and then every message of the connections it watches (``add``),
wherever they lie in the recording (a chunk copied whole is read for them too). It fills the conditions'
Timelines and the Replay's queues, which ``FilterChain.follow`` hands to each chain. ``check`` refuses a
condition topic that is not in the recording (exit 2); ``notes`` says what was read around (messages that did
not decode, messages that came after scans logged later than them had been filtered).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from scanbatch.chain.activity import Timeline, predicate
from scanbatch.chain.chain import FilterChain
from scanbatch.chain.messages import FieldReader, field_reader, ros2_name
from scanbatch.chain.replay import Replay
from scanbatch.chain.switches import DATA_TYPES, Condition
from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, RawMessage


@dataclass
class _Reading:
    """How one condition is read on one connection."""

    condition: Condition
    timeline: Timeline
    field: FieldReader
    holds: Callable[[Any], bool]


class Followed:
    """The condition topics (and parameter topics) of a run's chains, read as the recording goes by."""

    def __init__(self, chains: Iterable[FilterChain], replay: Replay | None = None) -> None:
        self.timelines: dict[Condition, Timeline] = {}
        for chain in chains:
            for condition in chain.conditions():
                self.timelines.setdefault(condition, Timeline())
        self.replay = replay
        self._readings: dict[int, list[_Reading]] = {}  # connection id -> the conditions read on it
        self._replayed: set[int] = set()
        self.evaluated_ns: int | None = None  # the latest log time a filtered batch reached (set by the job)
        self.late: dict[str, int] = {}  # topic -> messages logged before scans already filtered
        self.undecodable: dict[str, int] = {}

    @property
    def topics(self) -> frozenset[str]:
        """Every topic followed (condition topics, and the parameter topics with --replay-params)."""
        conditions = {c.topic for c in self.timelines}
        return frozenset(conditions | (self.replay.topics if self.replay is not None else set()))

    @property
    def connection_ids(self) -> frozenset[int]:
        return frozenset(self._readings.keys() | self._replayed)

    def __bool__(self) -> bool:
        return bool(self.timelines) or self.replay is not None

    def watch(self, connection: Connection) -> bool:
        """Whether the connection's messages are followed; a condition that cannot be read or cannot hold on it
        is a ScanbatchError (exit 2), said with the chain file and line."""
        followed = False
        for condition, timeline in self.timelines.items():
            if condition.topic != connection.topic:
                continue
            if not condition.field_given and ros2_name(connection.msgtype).replace("/msg/", "/") not in DATA_TYPES:
                raise ScanbatchError(
                    f"{condition.where}: {connection.topic} holds {connection.msgtype or 'messages of no type'}, "
                    "not a std_msgs Bool, String, Int*, UInt* or Float*; name the field to read (field: a.b)"
                )
            reader = field_reader(connection, condition.path, f"{condition.where}: {connection.topic}")
            holds = predicate(condition.test, reader, f"{condition.where}: {connection.topic}")
            self._readings.setdefault(connection.id, []).append(_Reading(condition, timeline, reader, holds))
            followed = True
        if self.replay is not None and self.replay.watch(connection):
            self._replayed.add(connection.id)
            followed = True
        return followed

    def add(self, message: RawMessage) -> None:
        """A message of a followed connection (others are ignored)."""
        identity = message.connection.id
        readings = self._readings.get(identity)
        if readings is None and identity not in self._replayed:
            return
        if self.evaluated_ns is not None and message.log_time <= self.evaluated_ns:
            topic = message.connection.topic
            self.late[topic] = self.late.get(topic, 0) + 1
        for reading in readings or ():
            try:
                value = reading.field(message.data)
            except ValueError:
                topic = message.connection.topic
                self.undecodable[topic] = self.undecodable.get(topic, 0) + 1
                continue
            reading.timeline.add(message.log_time, reading.holds(value))
        if identity in self._replayed:
            assert self.replay is not None
            self.replay.add(message)

    def check(self, seen: Mapping[str, Connection]) -> None:
        """Refuse a condition whose topic is not in the recording (``seen``: topic -> a connection of it)."""
        for condition in self.timelines:
            if condition.topic not in seen:
                close = difflib.get_close_matches(condition.topic, sorted(seen), n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]}?" if close else ""
                raise ScanbatchError(f"{condition.where}: topic {condition.topic} is not in the recording{hint}")

    def notes(self, seen: Mapping[str, Connection]) -> list[str]:
        """What the run read around, one line each (after the recording)."""
        notes = [
            f"{topic}: {count} messages did not decode as their definition; the condition kept its value before them"
            for topic, count in self.undecodable.items()
        ]
        notes += [
            f"{topic}: {count} messages were logged before scans that had already been filtered (the recording is "
            "not in log-time order there); those scans went by the messages before them"
            for topic, count in self.late.items()
        ]
        if self.replay is not None:
            notes += self.replay.check(seen)
        return notes
