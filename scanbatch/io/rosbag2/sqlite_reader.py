"""Reading ROS 2 bags in sqlite3 storage: scanbatch's own storage reader, on Python's sqlite3.

Each .db3 is opened read-only without writing anything beside it (see ``read_only``: immutable, or through
sqlite's lock-free VFS when a write-ahead log is there, whose rows are read too). Its topics table names the
connections (QoS text and type hash byte for byte), its message_definitions table their definitions, and
its messages are read in timestamp order. A one-file, uncompressed bag comes as one ``SqliteTable`` record,
which a sqlite3 writer copies whole (see sqlite_copy) and the job reads only the scans out of.
"""

from __future__ import annotations

import contextlib
import sqlite3
import tempfile
import urllib.parse
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from scanbatch.errors import DamagedInputError
from scanbatch.io.inflate import inflate
from scanbatch.io.records import (
    Connection,
    DamageLog,
    Native,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    Summary,
    Table,
    TopicCount,
    check_promised,
)

Spans = list[tuple[int, int, int, int]]  # per topics.id: messages, first and last timestamp
_SCHEMA_ENCODINGS = ("ros2msg", "ros2idl")


def read_only(db: Path) -> sqlite3.Connection:
    """A connection that reads ``db`` and writes nothing, beside it either (see ``read_only_uri``)."""
    log = has_log(db)
    conn = sqlite3.connect(read_only_uri(db, log), uri=True)
    if log:
        conn.execute("PRAGMA locking_mode=EXCLUSIVE")  # before the first read: the log's index is kept in memory
    return conn


def read_only_uri(db: Path, log: bool | None = None) -> str:
    """Read-only, without locks. Immutable when no write-ahead log is beside it; with one (``log``; whose rows
    immutable would skip) read through sqlite's lock-free VFS, to be used in exclusive locking mode so that the
    log's index is built in memory: a plain read-only connection would write its read marks into the ``-shm``
    beside the input, or create one."""
    where = f"file:{urllib.parse.quote(str(db))}?mode=ro"
    return where + ("&vfs=unix-none" if (has_log(db) if log is None else log) else "&immutable=1")


def has_log(db: Path) -> bool:
    """Whether ``db`` has a write-ahead log (a recorder still running, or one that stopped before checkpointing)."""
    return Path(f"{db}-wal").exists()


def explain(err: BaseException) -> str:
    """A sqlite error in the bag's terms."""
    text = str(err) or type(err).__name__
    if "locked" in text:
        return f"{text} (another process holds the database: is a recorder still running?)"
    if "malformed" in text or "not a database" in text or "no such table" in text or "no such column" in text:
        return f"the SQLite database is damaged ({text}); `sqlite3 FILE .recover` may rescue what is left"
    return text


@dataclass(frozen=True)
class SqliteTopic(Native):
    """A row of a .db3's topics table, as its database holds it."""

    db: Path
    topic_id: int
    name: str
    type: str
    serialization_format: str
    qos: str  # offered_qos_profiles, as stored ('' in databases of schema 1, which have none)
    type_hash: str  # type_description_hash ('' before schema 4)


class Database:
    """One .db3 file, read-only."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.conn = read_only(path)
            self.topics = self._topics()
            self.definitions = self._definitions()
        except sqlite3.Error as err:
            with contextlib.suppress(Exception):
                self.conn.close()
            raise DamagedInputError(f"{path}: {explain(err)}") from None

    def _columns(self, table: str) -> set[str]:
        return {row[1] for row in self.conn.execute(f"PRAGMA table_info({table})")}

    def _topics(self) -> list[SqliteTopic]:
        columns = self._columns("topics")
        if not columns or not self._columns("messages"):
            raise sqlite3.DatabaseError("no such table: it holds no topics and messages tables")
        qos = "offered_qos_profiles" if "offered_qos_profiles" in columns else "''"
        digest = "type_description_hash" if "type_description_hash" in columns else "''"
        rows = self.conn.execute(
            f"SELECT id, name, type, serialization_format, {qos}, {digest} FROM topics ORDER BY id"
        )
        return [
            SqliteTopic(self.path, int(i), str(name), str(kind), str(fmt or ""), str(q or ""), str(h or ""))
            for i, name, kind, fmt, q, h in rows
        ]

    def _definitions(self) -> dict[str, tuple[str, str]]:
        """type -> (encoding, text) from the message_definitions table (schema 4), the first row of each type."""
        if not self._columns("message_definitions"):
            return {}
        found: dict[str, tuple[str, str]] = {}
        rows = self.conn.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions ORDER BY id"
        )
        for kind, encoding, text in rows:
            found.setdefault(str(kind), (str(encoding or ""), str(text or "")))
        return found

    def messages(self, topic_ids: Iterable[int] | None = None) -> Iterator[tuple[int, int, bytes]]:
        """(topics.id, timestamp, data) in timestamp order (rows of one timestamp in the order they were stored);
        only those of ``topic_ids`` when given."""
        where = "" if topic_ids is None else f"WHERE topic_id IN ({', '.join(str(int(i)) for i in topic_ids)}) "
        yield from self.conn.execute(f"SELECT topic_id, timestamp, data FROM messages {where}ORDER BY timestamp, id")

    def spans(self) -> Spans:
        """Per topics.id that has rows: how many, the first and last timestamp (no payload is read)."""
        return self.conn.execute(
            "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id"
        ).fetchall()

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM messages").fetchone()[0])

    def holds(self, topic_id: int) -> bool:
        return (
            self.conn.execute("SELECT 1 FROM messages WHERE topic_id = ? LIMIT 1", (topic_id,)).fetchone() is not None
        )

    def first(self, topic_ids: Iterable[int]) -> tuple[int, int, bytes] | None:
        ids = ", ".join(str(int(i)) for i in topic_ids)
        return self.conn.execute(
            f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({ids}) ORDER BY timestamp, id LIMIT 1"
        ).fetchone()

    def close(self) -> None:
        self.conn.close()


class SqliteBagReader(Reader):
    """Reads a ROS 2 bag in sqlite3 storage (its storage files one after the other) or a lone .db3: every
    connection first, then the messages (or, for one uncompressed file, one SqliteTable).

    Storage files read on their own (split files, or without metadata.yaml) number their topics anew: a topic
    of a later file that the bag already has (same name and type) is that connection.
    """

    def __init__(
        self,
        files: list[Path],
        damage: DamageLog,
        info: SourceInfo,
        listed: dict[tuple[str, str], str] | None = None,
        max_chunk: int = 0,
        unpacked: tempfile.TemporaryDirectory[str] | None = None,
    ) -> None:
        """``listed``: the (name, type) -> type hash of the topics metadata.yaml lists (None: it was not read);
        ``info.compression_mode`` message: each message is decompressed, within ``max_chunk``; ``unpacked``: the
        temporary folder of files decompressed from per-file compression, removed on close."""
        self.damage = damage
        self.info = info
        self._max_chunk = max_chunk
        self._unpacked = unpacked
        self._databases: list[Database] = []
        with contextlib.ExitStack() as stack:
            for file in files:
                self._databases.append(database := Database(file))
                stack.callback(database.close)
            self._connections, self._mappings = self._merge(listed or {})
            if listed is not None:
                self._check_listed(listed)
            self._stack = stack.pop_all()  # all opened: closed by close()
        self._listed_count = info.message_count if listed is not None else None  # metadata.yaml's
        self._promised = self._listed_count if not damage.notes else None
        self._delivered = 0
        info.profile, info.storage, info.connections_first = "ros2", "sqlite3", True
        if info.message_count is None:  # no metadata.yaml to say: the databases do (for a progress bar)
            with contextlib.suppress(sqlite3.Error):
                info.message_count = sum(d.count() for d in self._databases)

    def _merge(self, listed: dict[tuple[str, str], str]) -> tuple[list[Connection], list[dict[int, Connection]]]:
        """The bag's connections, and per file its topics.id -> connection."""
        definitions: dict[str, tuple[str, str]] = {}  # type -> the first file's with a text, else the first's
        for database in self._databases:
            for kind, found in database.definitions.items():
                known = definitions.get(kind)
                if known is None or (found[1] and not known[1]):
                    definitions[kind] = found
        merged: dict[tuple[str, str], Connection] = {}
        mappings = []
        for database in self._databases:
            mapping = {}
            for topic in database.topics:
                key = (topic.name, topic.type)
                if key not in merged:
                    merged[key] = _connection(topic, len(merged) + 1, definitions.get(topic.type), listed.get(key))
                mapping[topic.topic_id] = merged[key]
            mappings.append(mapping)
        return list(merged.values()), mappings

    def _check_listed(self, listed: dict[tuple[str, str], str]) -> None:
        """A topic with rows that metadata.yaml does not list (rosbag2 and rosbags would not read it) is read all
        the same, with a word."""
        try:
            unlisted = sorted(
                {
                    topic.name
                    for database in self._databases
                    for topic in database.topics
                    if (topic.name, topic.type) not in listed and database.holds(topic.topic_id)
                }
            )
        except sqlite3.Error:
            return  # the messages pass names the damage
        if unlisted:
            self.damage.note(
                f"metadata.yaml does not list {', '.join(unlisted)}, which have messages",
                f"they were read from the database (`ros2 bag reindex {self.info.path}` rebuilds metadata.yaml)",
                lost=False,
            )

    def records(self) -> Iterator[Record]:
        yield from self._connections
        table = self._table()
        if table is not None:
            self._delivered += table.message_count
            yield table
        else:
            for database, mapping in zip(self._databases, self._mappings, strict=True):
                yield from self._messages(database, mapping)
        check_promised(self.damage, self._promised, self._delivered, "metadata.yaml's message counts")

    def _table(self) -> SqliteTable | None:
        if len(self._databases) != 1 or self.info.compression_mode:
            return None
        database = self._databases[0]
        try:
            spans = database.spans()
        except sqlite3.Error:
            return None  # read message by message, which reports the damage
        mapping = self._mappings[0]
        unknown = [(topic_id, count) for topic_id, count, _, _ in spans if topic_id not in mapping]
        if unknown:
            self._note_unknown(database, unknown)
        return SqliteTable(database.path, mapping, spans)

    def _messages(self, database: Database, mapping: dict[int, Connection]) -> Iterator[RawMessage]:
        compressed = self.info.compression_mode == "message"
        skipped: dict[str, list] = {}  # topic -> [count, first reason]: compressed messages that were refused
        unknown: dict[int, int] = {}  # topics.id the topics table does not have -> rows
        try:
            for topic_id, timestamp, data in database.messages():
                connection = mapping.get(topic_id)
                if connection is None:
                    unknown[topic_id] = unknown.get(topic_id, 0) + 1
                    continue
                self._delivered += 1
                if compressed:
                    try:
                        data = inflate(f"a zstd message on {connection.topic}", "zstd", data, self._max_chunk)
                    except DamagedInputError as err:
                        skipped.setdefault(connection.topic, [0, str(err)])[0] += 1
                        continue
                yield RawMessage(connection, timestamp, timestamp, data)
        except sqlite3.Error as err:
            self.damage.note(f"{database.path}: {explain(err)}", "the messages before the damage were read", True)
        for topic, (count, first) in skipped.items():
            self.damage.note(
                f"{database.path}: {count} messages on {topic} do not decompress within their allowance ({first})",
                "they were left out",
                lost=True,
            )
        if unknown:
            self._note_unknown(database, list(unknown.items()))

    def _note_unknown(self, database: Database, unknown: list[tuple[int, int]]) -> None:
        ids = ", ".join(str(topic_id) for topic_id, _ in unknown)
        self.damage.note(
            f"{database.path}: {sum(n for _, n in unknown)} messages name topic id {ids}, which its topics table "
            "does not hold",
            "they have no topic, and were left out",
            lost=True,
        )

    def summary(self) -> Summary | None:
        """Per file one query over its messages table (no payload read); metadata.yaml's count is checked
        against it. None for a bag compressed by rosbag2 (file or message mode: read in full instead)."""
        if self.info.compression_mode:
            return None
        counts: dict[str, TopicCount] = {}
        try:
            for database, mapping in zip(self._databases, self._mappings, strict=True):
                for topic_id, count, first, last in database.spans():
                    if topic_id in mapping:
                        counts.setdefault(mapping[topic_id].topic, TopicCount()).add(count, first, last)
        except sqlite3.Error:
            return None  # read in full, which names the damage
        total = sum(count.messages for count in counts.values())
        check_promised(self.damage, self._listed_count, total, "metadata.yaml's message counts")

        def first_message(topic: str) -> RawMessage | None:
            found = []
            for database, mapping in zip(self._databases, self._mappings, strict=True):
                ids = [i for i, c in mapping.items() if c.topic == topic]
                try:
                    row = database.first(ids) if ids else None
                except sqlite3.Error:
                    raise DamagedInputError(f"{database.path}: the first message of {topic} cannot be read") from None
                if row is not None:
                    found.append(RawMessage(mapping[row[0]], row[1], row[1], bytes(row[2])))
            return min(found, key=lambda m: m.log_time, default=None)

        return Summary(list(self._connections), counts, first_message)

    def close(self) -> None:
        self._stack.close()
        if self._unpacked is not None:
            self._unpacked.cleanup()


def _connection(
    topic: SqliteTopic, connection_id: int, definition: tuple[str, str] | None, listed_hash: str | None
) -> Connection:
    """A connection from its topics row; its definition from the message_definitions table (none: ''), its type
    hash as metadata.yaml lists it, else as the topics table holds it."""
    encoding, text = definition or ("", "")
    digest = listed_hash or topic.type_hash
    metadata = {"offered_qos_profiles": topic.qos} | ({"topic_type_hash": digest} if digest else {})
    return Connection(
        id=connection_id,
        topic=topic.name,
        msgtype=topic.type,
        encoding=topic.serialization_format,
        msgdef=text,
        schema_encoding=encoding if encoding in _SCHEMA_ENCODINGS else "",
        digest=digest,
        metadata=metadata,
        native=topic,
    )


class SqliteTable(Table):
    """Every message of a one-file, uncompressed sqlite3 bag, as one record.

    A sqlite3 writer copies it whole (a file copy, or inside sqlite: no row passes through Python); the job
    reads only the scan topics out of it. Any other writer reads it message by message.
    """

    def __init__(self, db: Path, by_storage_id: dict[int, Connection], spans: Spans) -> None:
        self.db = db
        self.spans = spans  # counted: metadata.yaml's counts may be wrong
        self.connections = {c.id: c for c in by_storage_id.values()}
        self.storage_ids = {c.id: topic_id for topic_id, c in by_storage_id.items()}  # ours -> topics.id
        per_topic = {topic_id: count for topic_id, count, _, _ in spans}
        self.counts = {c.id: per_topic.get(topic_id, 0) for topic_id, c in by_storage_id.items()}

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(i for i, count in self.counts.items() if count)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def messages(self) -> Iterator[RawMessage]:
        return self.messages_of(self.storage_ids)

    def messages_of(self, connection_ids: Iterable[int]) -> Iterator[RawMessage]:
        """The messages of these connections in timestamp order, read with one plain query."""
        ours = {self.storage_ids[i]: self.connections[i] for i in connection_ids if i in self.storage_ids}
        if not ours:
            return
        try:
            with contextlib.closing(read_only(self.db)) as conn:
                rows = conn.execute(
                    "SELECT topic_id, timestamp, data FROM messages "
                    f"WHERE topic_id IN ({', '.join(str(int(i)) for i in ours)}) ORDER BY timestamp, id"
                )
                for topic_id, timestamp, data in rows:
                    yield RawMessage(ours[topic_id], timestamp, timestamp, data)
        except sqlite3.Error as err:
            raise DamagedInputError(f"{self.db}: {explain(err)}") from None
