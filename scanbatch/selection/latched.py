"""What a cut recording keeps from before --start: the state a player would have had at the cut.

``rosbag filter`` and ``ros2 bag convert`` keep nothing from before a cut, so a recording cut at 60 s plays
without its static transforms and maps; scanbatch keeps them (its own choice, README "Cutting by time"):
every message of the static-transform topics (each publisher's transforms), and the last message before
--start of every other latched connection (ROS1 ``latching=1``, ROS 2 transient-local durability), with
their own log times. A ROS1 connection is one publisher; a ROS 2 recording does not tell a topic's
publishers apart, so there it is the topic's last message.
"""

from __future__ import annotations

from collections.abc import Collection

from scanbatch.io import Connection, RawMessage
from scanbatch.latching import is_latched


class BeforeStart:
    """Chooses, message by message, what to keep of the messages logged before --start."""

    def __init__(self, static_topics: Collection[str]) -> None:
        self.static_topics = frozenset(static_topics)
        self.static_ids: set[int] = set()  # connections of a static-transform topic: every message kept
        self.latched_ids: set[int] = set()  # other latched connections: the last message kept
        self._held: dict[int, RawMessage] = {}
        self.kept = 0  # messages from before --start written so far (the released ones included)
        self.passed = 0  # messages of latched connections a later one of theirs replaced

    def watch(self, connection: Connection) -> None:
        if connection.topic in self.static_topics:
            self.static_ids.add(connection.id)
        elif is_latched(connection):
            self.latched_ids.add(connection.id)

    @property
    def connection_ids(self) -> frozenset[int]:
        """The connections whose messages before --start may be kept."""
        return frozenset(self.static_ids | self.latched_ids)

    @property
    def holding(self) -> bool:
        return bool(self._held)

    def take(self, message: RawMessage) -> RawMessage | None:
        """A message logged before --start: itself when it is to be written now (static transforms), else None
        (held, when it is the latest of a latched connection, until ``release``)."""
        connection_id = message.connection.id
        if connection_id in self.static_ids:
            self.kept += 1
            return message
        if connection_id in self.latched_ids:
            held = self._held.get(connection_id)
            if held is None or held.log_time <= message.log_time:
                self._held[connection_id] = message
            self.passed += held is not None
        return None

    def release(self) -> list[RawMessage]:
        """The held latched messages in log-time order (once --start is reached, or at the end of the input)."""
        out = sorted(self._held.values(), key=lambda m: m.log_time)
        self._held.clear()
        self.kept += len(out)
        return out
