"""The recording's TF topics (and --static-transform) streamed into one TransformBuffer as they go past."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, RawMessage
from scanbatch.tf.buffer import TransformBuffer
from scanbatch.tf.gate import CACHE_NS, TfGate
from scanbatch.tf.messages import TfDecodeError, TransformRecord, decode_tf

DYNAMIC_TOPICS = ("/tf",)
STATIC_TOPICS = ("/tf_static",)
_PRUNE_EVERY = 2000  # accepted transforms between two prunings


class TfFeed:
    """Decodes the messages of the TF topics into ``buffer``: /tf as dynamic, /tf_static as static."""

    def __init__(
        self,
        dynamic_topics: Iterable[str] = DYNAMIC_TOPICS,
        static_topics: Iterable[str] = STATIC_TOPICS,
        static_transforms: Iterable[TransformRecord] = (),
        required: Iterable[str] = (),
    ) -> None:
        self.buffer = TransformBuffer()
        self.dynamic_topics = tuple(dynamic_topics)
        self.static_topics = tuple(static_topics)
        self.required = tuple(required)  # TF topics the user named: each must be in the recording
        self._static: dict[int, bool] = {}  # TF connection id -> carries static transforms
        self._seen: set[str] = set()
        self.messages: Counter[str] = Counter()  # TF messages read, by topic
        self.undecodable = 0
        self._pruned_at = 0
        for record in static_transforms:
            self.buffer.set_transform(record, static=True, pinned=True)

    def watch(self, connection: Connection) -> None:
        """Note a connection; a TF topic of another type is a user mistake."""
        static = connection.topic in self.static_topics
        if not static and connection.topic not in self.dynamic_topics:
            return
        if not connection.is_tf:
            raise ScanbatchError(
                f"topic {connection.topic} holds {connection.msgtype or 'an unknown type'}, not tf2_msgs/TFMessage"
            )
        self._static[connection.id] = static
        self._seen.add(connection.topic)

    @property
    def connection_ids(self) -> frozenset[int]:
        """The input connections that carry transforms."""
        return frozenset(self._static)

    def add(self, message: RawMessage) -> bool:
        """Put a TF message's transforms into the buffer; False if the message is not on a TF topic."""
        static = self._static.get(message.connection.id)
        if static is None:
            return False
        self.messages[message.connection.topic] += 1
        try:
            records = decode_tf(message.data, message.connection.encoding)
        except TfDecodeError:
            self.undecodable += 1
            return True
        self.buffer.add(records, static)
        return True

    def prune(self, gates: Iterable[TfGate]) -> None:
        """Forget dynamic transforms tf would have dropped: 10 s older than every scan still to be filtered."""
        if self.buffer.version - self._pruned_at < _PRUNE_EVERY:
            return
        self._pruned_at = self.buffer.version
        oldest = [s for s in (g.oldest_stamp() for g in gates) if s is not None]
        newest = self.buffer.newest_ns()
        horizon = min(oldest) if oldest else newest
        if horizon is not None:
            self.buffer.prune(horizon - CACHE_NS)

    def check(self) -> None:
        """Every TF topic the user named must have been in the recording."""
        for topic in self.required:
            if topic not in self._seen:
                raise ScanbatchError(f"TF topic {topic} is not in the recording")

    def summary(self) -> dict[str, Any]:
        return {
            "messages": dict(self.messages),
            "undecodable": self.undecodable,
            "rejected": dict(self.buffer.rejected),
            "lookup_failures": dict(self.buffer.failures),
        }
