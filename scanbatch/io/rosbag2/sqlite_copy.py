"""Copying a sqlite3 bag's messages into the sqlite3 bag rosbags is writing, without a row passing through Python.

Two ways: the output database becomes a file copy of the input one (``FileAdoption``, copied on a thread
while the scans are filtered), or the rows are copied inside sqlite (``copy_table``). Both then account for
the copied messages as rosbags' ``Writer.write`` would, for its metadata.yaml.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sqlite3
import threading
import urllib.parse
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.rosbag2 import WriterError
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from scanbatch.errors import OutputError

Spans = list[tuple[int, int, int, int]]  # per topics.id: messages, first and last timestamp

_TABLES = ("schema", "metadata", "topics", "message_definitions", "messages")
_OWN_TABLES = ("schema", "topics", "message_definitions")  # rosbags' writer fills these itself
_STEP = 1 << 26  # bytes per sendfile call: the copy checks for cancellation between them


@contextlib.contextmanager
def writing() -> Iterator[None]:
    """sqlite's and rosbags' write failures (disk full: 'disk I/O error') as one clear OutputError."""
    try:
        yield
    except (sqlite3.Error, WriterError, OSError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err) or type(err).__name__
        raise OutputError(f"writing the output failed: {reason}") from None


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


def same_schema(db: Path) -> bool:
    """Whether ``db`` has the tables and columns of the sqlite3 bags rosbags writes (schema version 4)."""
    try:
        source = read_only(db)
        fresh = sqlite3.connect(":memory:")
        try:
            fresh.executescript(Sqlite3Writer.SQLITE_SCHEMA)
            return all(_columns(source, t) == _columns(fresh, t) for t in _TABLES)
        finally:
            source.close()
            fresh.close()
    except sqlite3.Error:
        return False


def _columns(conn: sqlite3.Connection, table: str) -> list[tuple]:
    return [row[1:3] for row in conn.execute(f"PRAGMA table_info({table})")]


class FileAdoption:
    """The output database becoming a file copy of the input one (nothing is re-stored), copied on a thread
    while the scans are filtered (sendfile holds no GIL), then checked there (``PRAGMA quick_check``).

    Only when nothing was written yet, the input has no write-ahead log (whose rows a file copy would
    miss) and its topic ids are the ids rosbags gave the same topics, so every copied row already points
    at its topic. Until ``finish``, rosbags' writer works on an in-memory copy of its own database (new
    topics land there) and no rows may be inserted; ``finish`` waits for the copy, puts rosbags' rows of
    its own tables (schema, topics, definitions) into it, and makes it the writer's database
    (``storage.conn``/``cursor``). A copy that fails its check is replaced by rosbags' own database and
    what can be read of the input, row by row (``salvage``).
    """

    def __init__(self, bag: Bag2Writer, db: Path, spans: Spans, targets: dict[int, Any]) -> None:
        storage = bag.storage
        own: sqlite3.Connection = storage.conn
        own.commit()
        memory = sqlite3.connect(":memory:")
        own.backup(memory)
        own.close()
        storage.conn, storage.cursor = memory, memory.cursor()
        self._bag, self._db, self._spans, self._targets = bag, db, spans, targets
        self._target = Path(storage.path)
        self._cancelled = threading.Event()
        self._error: OSError | None = None
        self._damage: str | None = None  # what quick_check found wrong
        self._thread = threading.Thread(target=self._copy, name="scanbatch-db-copy", daemon=True)
        self._thread.start()

    def _copy(self) -> None:
        try:
            with open(self._db, "rb") as src, open(self._target, "wb") as dst:
                offset, size = 0, os.fstat(src.fileno()).st_size
                try:
                    while offset < size and not self._cancelled.is_set():
                        sent = os.sendfile(dst.fileno(), src.fileno(), offset, min(_STEP, size - offset))
                        if sent == 0:
                            break
                        offset += sent
                except OSError as err:
                    if offset or err.errno not in {errno.EINVAL, errno.ENOSYS}:  # no sendfile between these files
                        raise
                    shutil.copyfileobj(src, dst, _STEP)
        except OSError as err:
            self._error = err
            return
        if not self._cancelled.is_set():
            self._damage = _damage(self._target)

    def finish(self) -> list[tuple[str, int]]:
        """Wait for the copy, then make it the writer's database; a failure is an OutputError (the copy
        cannot be undone into rosbags' own database). Returns what a damaged input lost: (note, messages)."""
        self._thread.join()
        if self._error is not None:
            raise OutputError(f"writing the output failed: {self._error.strerror or self._error}")
        storage = self._bag.storage
        memory: sqlite3.Connection = storage.conn
        with writing():
            if self._damage is not None:  # start again from rosbags' own database
                self._target.unlink()
                conn = sqlite3.connect(f"file:{self._target}", uri=True)
                memory.commit()  # a backup waits forever on its source's open transaction
                memory.backup(conn)
                memory.close()
                storage.conn, storage.cursor = conn, conn.cursor()
                copied, lost = salvage(conn, self._db, self._targets)
                account(self._bag, copied, self._targets)
                note = (
                    f"{self._db}: the SQLite database is damaged ({self._damage}); {lost} of its messages could "
                    "not be read (`sqlite3 FILE .recover` may rescue them)"
                )
                return [(note, lost)] if lost else []
            own = {table: memory.execute(f"SELECT * FROM {table}").fetchall() for table in _OWN_TABLES}
            memory.close()
            conn = sqlite3.connect(f"file:{self._target}", uri=True)
            storage.conn, storage.cursor = conn, conn.cursor()
            conn.execute("DELETE FROM metadata")  # rosbags writes its own at close
            for table, rows in own.items():
                conn.execute(f"DELETE FROM {table}")
                if rows:
                    conn.executemany(f"INSERT INTO {table} VALUES ({', '.join('?' * len(rows[0]))})", rows)
        account(self._bag, self._spans, self._targets)
        return []

    def cancel(self) -> None:
        self._cancelled.set()
        self._thread.join()


def _damage(db: Path) -> str | None:
    """What sqlite's quick_check finds wrong with a database (None: nothing)."""
    try:
        with contextlib.closing(read_only(db)) as conn:
            first = conn.execute("PRAGMA quick_check(1)").fetchone()[0]
    except sqlite3.DatabaseError as err:
        return str(err)
    return None if first == "ok" else " ".join(str(first).replace("*** in database main ***", "").split())


def salvage(conn: sqlite3.Connection, db: Path, targets: dict[int, Any]) -> tuple[Spans, int]:
    """Copy, row by row and in id order, the messages of a damaged database that can still be read;
    return the spans of what was copied and how many rows of ``targets`` topics could not be."""
    copied: dict[int, list[int]] = {}  # topics.id -> [count, first, last]
    expected = 0
    with contextlib.closing(read_only(db)) as source:
        try:
            ids = [row[0] for row in source.execute("SELECT id FROM messages ORDER BY id")]
        except sqlite3.DatabaseError:
            ids = []  # the table itself is unreadable
        with contextlib.suppress(sqlite3.DatabaseError):
            counted = source.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall()
            expected = sum(count for topic_id, count in counted if topic_id in targets)
        for row_id in ids:
            try:
                topic_id, stamp, data = source.execute(
                    "SELECT topic_id, timestamp, data FROM messages WHERE id = ?", (row_id,)
                ).fetchone()
            except sqlite3.DatabaseError:
                continue
            if topic_id in targets:
                conn.execute(
                    "INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                    (targets[topic_id].id, stamp, data),
                )
                span = copied.setdefault(topic_id, [0, stamp, stamp])
                span[0] += 1
                span[1], span[2] = min(span[1], stamp), max(span[2], stamp)
    total = sum(count for count, _, _ in copied.values())
    return [(topic_id, *span) for topic_id, span in copied.items()], max(expected - total, 0)


def account(bag: Bag2Writer, spans: Spans, targets: dict[int, Any]) -> None:
    """What rosbags' Writer.write keeps per message, for messages stored behind its back."""
    for topic_id, count, first, last in spans:
        if topic_id in targets:
            bag.counts[targets[topic_id].id] += count
            bag.min_timestamp = min(bag.min_timestamp, first)
            bag.max_timestamp = max(bag.max_timestamp, last)


def copy_table(bag: Bag2Writer, db: Path, spans: Spans, targets: dict[int, Any]) -> None:
    """INSERT ... SELECT every message of ``db`` into the bag being written, renumbering topics, then
    account for them.

    Uses rosbags' Sqlite3Writer connection and Writer bookkeeping (``storage.conn``, ``counts``,
    ``min_timestamp``, ``max_timestamp``); an AttributeError there makes the caller fall back.
    """
    conn: sqlite3.Connection = bag.storage.conn
    conn.commit()  # ATTACH is refused inside a transaction
    conn.execute("PRAGMA locking_mode=EXCLUSIVE")  # for the attached input (see read_only_uri), then back
    try:
        conn.execute("ATTACH DATABASE ? AS source", (read_only_uri(db),))
    finally:
        conn.execute("PRAGMA main.locking_mode=NORMAL")
    try:
        renumber = " ".join(f"WHEN {int(a)} THEN {int(b.id)}" for a, b in targets.items())
        conn.execute(
            f"INSERT INTO messages (topic_id, timestamp, data) SELECT CASE topic_id {renumber} END, timestamp, data "
            f"FROM source.messages WHERE topic_id IN ({', '.join(str(int(a)) for a in targets)}) ORDER BY id"
        )
        conn.commit()
    finally:
        with contextlib.suppress(sqlite3.Error):
            conn.commit()
            conn.execute("DETACH DATABASE source")
            conn.execute("PRAGMA locking_mode=NORMAL")
    account(bag, spans, targets)
