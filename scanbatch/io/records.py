"""What every recording family reads and writes: connections, raw messages, extra records, chunks and tables,
and the reader and writer protocols.

A reader yields records in file order (see ``Reader.records``); a writer takes them. A record that a writer
of the same family can copy whole (a chunk, a table) says which connections it holds, so that the job can
take out only the scans; each family's own classes (its ``Native`` of a connection, its chunks) are known
only to that family's reader and writer, never compared with another family's.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any, NamedTuple, Protocol

if TYPE_CHECKING:
    from typing_extensions import Self

LASERSCAN_TYPES = frozenset({"sensor_msgs/LaserScan", "sensor_msgs/msg/LaserScan"})
TF_TYPES = frozenset({"tf2_msgs/TFMessage", "tf2_msgs/msg/TFMessage", "tf/tfMessage", "tf/msg/tfMessage"})

MCAP, ROSBAG1, ROSBAG2 = "mcap", "rosbag1", "rosbag2"
FAMILIES = (MCAP, ROSBAG1, ROSBAG2)
STDIO = "-"  # INPUT or OUTPUT: standard input or output


class Native:
    """A family's own record of a connection (an MCAP channel and its schema, a ROS1 connection record, a row of
    a sqlite3 bag's topics table), for a writer of that family to copy from. Each family subclasses it; a
    writer looks only for its own family's class, and builds any other connection from the Connection's fields.
    """

    __slots__ = ()


@dataclass(frozen=True)
class Connection:
    """A topic as one recording stores it (a ROS1 connection, an MCAP channel, a ROS2 topic).

    ``metadata`` holds the family's connection metadata as MCAP channel metadata spells it
    (``callerid``/``latching`` for ROS1, ``offered_qos_profiles`` for ROS 2), so writers of another
    family can carry it over; ``native`` is the reader's own record (see ``Native``), None for a connection
    scanbatch makes (filtered scans, clouds).
    """

    id: int
    topic: str
    msgtype: str  # as the recording names it: sensor_msgs/LaserScan or sensor_msgs/msg/LaserScan
    encoding: str  # message encoding: ros1, cdr, or another MCAP encoding
    msgdef: str  # message definition text ('' when the recording has none)
    schema_encoding: str  # ros1msg, ros2msg, ros2idl, or '' when unknown
    digest: str = ""  # md5sum (ROS1) or type hash (ROS 2), '' when unknown
    metadata: Mapping[str, str] = field(default_factory=dict)
    native: Native | None = field(default=None, compare=False, repr=False)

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
    """A record that is not a message (an MCAP attachment or metadata record), copied as is within a family."""

    family: str
    kind: str  # attachment or metadata
    name: str
    native: object  # the family's own record


class Stored(abc.ABC):
    """Stored messages a writer of the same family can copy whole; anyone else reads them out."""

    @property
    @abc.abstractmethod
    def channel_ids(self) -> frozenset[int]:
        """The connections with messages here."""

    @property
    @abc.abstractmethod
    def message_count(self) -> int: ...

    @abc.abstractmethod
    def messages(self) -> Iterable[RawMessage]:
        """Every message."""

    @abc.abstractmethod
    def messages_of(self, connection_ids: Iterable[int]) -> Iterable[RawMessage]:
        """The messages of these connections only (cheap: read through an index), in file order."""


class Chunk(Stored):
    """A block of stored messages small enough to hold whole (an MCAP or ROS1 bag chunk), with its index."""

    @abc.abstractmethod
    def messages(self) -> list[RawMessage]: ...

    @abc.abstractmethod
    def messages_of(self, connection_ids: Iterable[int]) -> list[RawMessage]: ...

    @abc.abstractmethod
    def validate(self) -> None:
        """Raise DamagedInputError if the chunk does not decompress (or fails its checksum)."""

    @abc.abstractmethod
    def release(self) -> None:
        """Forget the decompressed content, if kept (the messages taken out of it are copies)."""


class Table(Stored):
    """Every message of a storage that is read as it is needed, never held (a sqlite3 bag's messages table):
    copied whole by a writer of the same storage, read row by row by any other."""

    @abc.abstractmethod
    def messages(self) -> Iterator[RawMessage]: ...

    @abc.abstractmethod
    def messages_of(self, connection_ids: Iterable[int]) -> Iterator[RawMessage]: ...


Record = Connection | RawMessage | Extra | Chunk | Table


@dataclass
class SourceInfo:
    """What a writer needs to know of the input to write a like-for-like output."""

    family: str
    path: str
    profile: str = ""  # the ROS profile of its messages: ros1, ros2 (an MCAP file: its header's)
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


def zeros_from(stream: IO[bytes], start: int) -> int:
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


@dataclass
class TopicCount:
    """One topic as a recording's summary tells it (several storage files add up)."""

    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, messages: int, first_ns: int | None, last_ns: int | None) -> None:
        self.messages += messages
        if first_ns is not None:
            self.first_ns = first_ns if self.first_ns is None else min(self.first_ns, first_ns)
        if last_ns is not None:
            self.last_ns = last_ns if self.last_ns is None else max(self.last_ns, last_ns)


@dataclass
class Summary:
    """What a recording's own summary or index tells without reading its messages: every connection, per topic
    its count and first and last log times, and a way to read one topic's first message by log time (which may
    raise DamagedInputError: then the recording is read message by message, and the damage named)."""

    connections: list[Connection]
    counts: dict[str, TopicCount]
    first_message: Callable[[str], RawMessage | None]


Handle = Any  # what a writer's add_connection returns, for its write and write_block


class Reader(Protocol):
    """Reads one recording; use it as a context manager (closed on leaving)."""

    info: SourceInfo
    damage: DamageLog

    def records(self) -> Iterator[Record]:
        """Connections (each before its first message), messages, extras, chunks and tables, in file order."""
        ...

    def summary(self) -> Summary | None:
        """The recording's own counts, without reading its messages; None when it keeps none that can be used
        (then read its records). Call it before ``records``, or instead of it."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()


class Writer(Protocol):
    """Writes one recording; as a context manager it is closed (finished) on leaving, or aborted when an
    exception leaves it (the caller removes what was written)."""

    lost: list[tuple[str, int]]  # after close(): copied chunks found damaged and left out (note, messages)
    kept_metadata: frozenset[str] | None  # the connection metadata keys the output can hold (None: every one)

    def add_connection(self, like: Connection, topic: str) -> Handle:
        """Register a connection like ``like`` under ``topic``; returns the handle ``write`` takes."""
        ...

    def write(self, handle: Handle, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None: ...

    def write_block(self, handle: Handle, like: list[RawMessage], payloads: Any) -> None:
        """Write one message per row of ``payloads`` (an (n, size) uint8 array) with the times and sequence
        numbers of the messages in ``like``."""
        ...

    def copy_extra(self, extra: Extra) -> str | None:
        """Copy an attachment or metadata record; returns why it could not be (the output has no place for it)."""
        ...

    def copy_chunk(self, chunk: Chunk) -> bool:
        """Copy a chunk whole if this writer can (its own family's, same connection ids); else False."""
        ...

    def copy_table(self, table: Table) -> bool:
        """Copy a table whole if this writer can (its own storage's, same topics); else False."""
        ...

    def close(self) -> None:
        """Finish the recording (indexes, summary)."""
        ...

    def abort(self) -> None:
        """Stop without finishing; the caller removes what was written."""
        ...

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        if kind is not None:
            self.abort()
            return
        try:
            self.close()
        except BaseException:
            self.abort()
            raise
