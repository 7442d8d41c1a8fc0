"""What every recording family reads and writes: connections, raw messages, and extra records."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, BinaryIO, NamedTuple, Protocol

LASERSCAN_TYPES = frozenset({"sensor_msgs/LaserScan", "sensor_msgs/msg/LaserScan"})
TF_TYPES = frozenset({"tf2_msgs/TFMessage", "tf2_msgs/msg/TFMessage", "tf/tfMessage", "tf/msg/tfMessage"})

MCAP, ROSBAG1, ROSBAG2 = "mcap", "rosbag1", "rosbag2"
FAMILIES = (MCAP, ROSBAG1, ROSBAG2)


@dataclass(frozen=True)
class Connection:
    """A topic as one recording stores it (a ROS1 connection, an MCAP channel, a ROS2 topic).

    ``metadata`` holds the family's connection metadata as MCAP channel metadata spells it
    (``callerid``/``latching`` for ROS1, ``offered_qos_profiles`` for ROS 2), so writers of another
    family can carry it over; ``native`` is the reader library's own record, for writers of the same
    family that copy everything.
    """

    id: int
    topic: str
    msgtype: str  # as the recording names it: sensor_msgs/LaserScan or sensor_msgs/msg/LaserScan
    encoding: str  # message encoding: ros1, cdr, or another MCAP encoding
    msgdef: str  # message definition text ('' when the recording has none)
    schema_encoding: str  # ros1msg, ros2msg, ros2idl, or '' when unknown
    digest: str = ""  # md5sum (ROS1) or type hash (ROS 2), '' when unknown
    metadata: Mapping[str, str] = field(default_factory=dict)
    native: Any = field(default=None, compare=False, repr=False)

    @property
    def is_laserscan(self) -> bool:
        return self.msgtype in LASERSCAN_TYPES

    @property
    def is_tf(self) -> bool:
        return self.msgtype in TF_TYPES


class RawMessage(NamedTuple):
    """One message exactly as stored: never decoded unless it is a scan to filter."""

    connection: Connection
    log_time: int  # ns
    publish_time: int  # ns (the log time where the family does not store one)
    data: bytes
    sequence: int = 0


class Extra(NamedTuple):
    """A record that is not a message (MCAP attachment or metadata), copied as is within a family."""

    family: str
    kind: str
    native: Any


class Chunk(Protocol):
    """A block of stored messages a writer of the same family can copy whole (an MCAP chunk)."""

    family: str
    bounded: bool  # small enough to read whole (a chunk); False for a whole bag's table

    @property
    def channel_ids(self) -> frozenset[int]: ...

    @property
    def message_count(self) -> int: ...

    @property
    def span(self) -> tuple[int, int] | None:
        """The log times of its first and last message, from its index (None when it has no message)."""
        ...

    @property
    def counts(self) -> dict[int, int]:
        """Messages per connection, from its index."""
        ...

    def messages(self) -> list[RawMessage]:
        """Every message in the chunk."""
        ...

    def messages_of(self, connection_ids: frozenset[int] | set[int]) -> Iterable[RawMessage]:
        """The messages of these connections only (cheap: read through the chunk's index), in file order."""
        ...

    def validate(self) -> None:
        """Raise DamagedInputError if the chunk does not decompress (or fails its checksum)."""
        ...

    def release(self) -> None:
        """Forget the decompressed content, if kept (the messages taken out of it are copies)."""
        ...


Record = Connection | RawMessage | Extra | Chunk


@dataclass
class SourceInfo:
    """What a writer needs to know of the input to write a like-for-like output."""

    family: str
    path: str
    profile: str = ""  # MCAP profile: ros1, ros2
    compression: str = ""  # MCAP: zstd/lz4/''; ROS1: bz2/lz4/''; ROS 2: zstd or ''
    compression_mode: str = ""  # ROS 2 bags: file or message
    storage: str = ""  # ROS 2 bags: sqlite3 or mcap
    custom_data: dict[str, str] = field(default_factory=dict)
    message_count: int | None = None  # when the index tells it without a full pass
    channel_ids: frozenset[int] = frozenset()  # MCAP: every channel id the summary lists (new ids avoid them)
    schema_ids: frozenset[int] = frozenset()  # MCAP: likewise for schemas
    connections_first: bool = False  # every connection comes before the first other record (an index has them)
    mcap_channels: bool = False  # connections are MCAP channels keeping their file's ids (chunks can be copied)
    chunk_compression: str = ""  # MCAP chunks (mcap_channels): their compression, once the first one is seen
    first_ns: int | None = None  # the log times of the first and last message, as the index states them
    last_ns: int | None = None


def zeros_from(stream: BinaryIO, start: int) -> int:
    """How many zero bytes a seekable stream holds from ``start`` on (read in blocks: a zero-filled tail, where
    a recorder lost power, can be long)."""
    stream.seek(start)
    count = 0
    while block := stream.read(1 << 20):
        rest = block.lstrip(b"\0")
        count += len(block) - len(rest)
        if rest:
            break
    return count


class DamageLog:
    """What a reader found damaged and how it went on; with ``strict`` the first finding is an error instead.

    ``lost`` says whether data could not be read (exit code 1) or the damage was worked around with
    nothing lost (a warning, exit code 0).
    """

    def __init__(self, path: str, strict: bool) -> None:
        self.path = path
        self.strict = strict
        self.notes: list[str] = []
        self.lost = False

    def note(self, problem: str, remedy: str, lost: bool) -> None:
        if self.strict:
            from scanbatch.errors import RefusedDamageError

            raise RefusedDamageError(f"{self.path}: {problem.removeprefix(f'{self.path}: ')} (refused: --strict)")
        self.notes.append(f"{problem.removeprefix(f'{self.path}: ')}; {remedy}")
        self.lost = self.lost or lost


def check_promised(damage: DamageLog, promised: int | None, read: int, counter: str) -> None:
    """Data lost that no read error showed: the recording's own count (``counter``: MCAP statistics, metadata.yaml,
    a bag's index) promises more messages than were read."""
    if promised is not None and read < promised:
        damage.note(
            f"{counter} count {promised} messages, but {read} could be read",
            f"{promised - read} messages are lost",
            lost=True,
        )


class Reader(Protocol):
    info: SourceInfo
    damage: DamageLog

    def records(self) -> Iterator[Record]:
        """Connections (each before its first message), messages, and extras, in file order."""
        ...

    def close(self) -> None: ...


class Writer(Protocol):
    lost: list[tuple[str, int]]  # after close(): copied chunks found damaged and left out (note, messages)
    kept_metadata: frozenset[str] | None  # the connection metadata keys the output can hold (None: every one)

    def add_connection(self, like: Connection, topic: str) -> Any:
        """Register a connection like ``like`` under ``topic``; returns the handle ``write`` takes."""
        ...

    def write(self, handle: Any, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None: ...

    def write_block(self, handle: Any, like: list[RawMessage], payloads: Any) -> None:
        """Write one message per row of ``payloads`` (an (n, size) uint8 array) with the times and sequence
        numbers of the messages in ``like``."""
        ...

    def copy_extra(self, extra: Extra) -> str | None:
        """Copy an attachment or metadata record; returns why it could not be (the output has no place for it)."""
        ...

    def copy_chunk(self, chunk: Chunk) -> bool:
        """Copy a chunk whole if this writer can (same family, same connection ids); else False."""
        ...

    def close(self) -> None:
        """Finish the recording (indexes, summary)."""
        ...

    def abort(self) -> None:
        """Stop without finishing; the caller removes what was written."""
        ...
