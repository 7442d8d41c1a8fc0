"""Copying a sqlite3 bag's messages into the sqlite3 bag being written, without a row passing through Python.

Two ways: the output database becomes a file copy of the input one (``FileAdoption``, copied on a thread
while the scans are filtered), or the rows are copied inside sqlite (``copy_table``). Both then account for
the copied messages in the output's BagDatabase, for its metadata.yaml.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from scanbatch.errors import OutputError
from scanbatch.io.rosbag2.sqlite_reader import Spans, read_only, read_only_uri

if TYPE_CHECKING:
    from scanbatch.io.rosbag2.sqlite_database import BagDatabase

_TABLES = ("schema", "metadata", "topics", "message_definitions", "messages")
_STEP = 1 << 26  # bytes per sendfile call: the copy checks for cancellation between them


@contextlib.contextmanager
def writing() -> Iterator[None]:
    """sqlite's write failures (disk full: 'disk I/O error') as one clear OutputError."""
    try:
        yield
    except (sqlite3.Error, OSError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err) or type(err).__name__
        raise OutputError(f"writing the output failed: {reason}") from None


def same_schema(db: Path, schema: str) -> bool:
    """Whether ``db`` has the tables and columns ``schema`` (the SQL that creates them) makes."""
    try:
        with contextlib.closing(read_only(db)) as source, contextlib.closing(sqlite3.connect(":memory:")) as fresh:
            fresh.executescript(schema)
            return all(_columns(source, t) == _columns(fresh, t) for t in _TABLES)
    except sqlite3.Error:
        return False


def _columns(conn: sqlite3.Connection, table: str) -> list[tuple[str, str]]:
    return [(row[1], row[2]) for row in conn.execute(f"PRAGMA table_info({table})")]


class FileAdoption:
    """The output database becoming a file copy of the input one (nothing is re-stored), copied on a thread
    while the scans are filtered (sendfile holds no GIL), then checked there (``PRAGMA quick_check``).

    Only when nothing was written yet (the output database does not exist), the input has no write-ahead log
    (whose rows a file copy would miss) and its topic ids are the ids the output gave the same topics, so every
    copied row already points at its topic. Until ``finish`` the output's topics are kept in its BagDatabase
    alone and no rows may be inserted; ``finish`` waits for the copy, puts the output's own rows (schema,
    topics, definitions) into it and makes it the output database. A copy that fails its check is replaced by
    a new database and what can be read of the input, row by row (``salvage``).
    """

    def __init__(self, database: BagDatabase, db: Path, spans: Spans, targets: dict[int, int]) -> None:
        assert database.conn is None  # nothing is in the output database yet
        self._database, self._db, self._spans, self._targets = database, db, spans, targets
        self._target = database.path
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
        """Wait for the copy, then make it the output database; a failure is an OutputError. Returns what a
        damaged input lost: (note, messages)."""
        self._thread.join()
        if self._error is not None:
            raise OutputError(f"writing the output failed: {self._error.strerror or self._error}")
        database = self._database
        with writing():
            if self._damage is not None:  # start again from a new database
                self._target.unlink()
                copied, lost = salvage(database.connection(), self._db, self._targets)
                database.account(copied, self._targets)
                note = (
                    f"{self._db}: the SQLite database is damaged ({self._damage}); {lost} of its messages could "
                    "not be read (`sqlite3 FILE .recover` may rescue them)"
                )
                return [(note, lost)] if lost else []
            database.conn = sqlite3.connect(self._target)
            database.put_own_rows()
        database.account(self._spans, self._targets)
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


def salvage(conn: sqlite3.Connection, db: Path, targets: dict[int, int]) -> tuple[Spans, int]:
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
                    (targets[topic_id], stamp, data),
                )
                span = copied.setdefault(topic_id, [0, stamp, stamp])
                span[0] += 1
                span[1], span[2] = min(span[1], stamp), max(span[2], stamp)
    total = sum(count for count, _, _ in copied.values())
    spans = [(topic_id, count, first, last) for topic_id, (count, first, last) in copied.items()]
    return spans, max(expected - total, 0)


def copy_table(database: BagDatabase, db: Path, spans: Spans, targets: dict[int, int]) -> None:
    """INSERT ... SELECT every message of ``db`` into the output database, renumbering topics, then account
    for them."""
    conn = database.connection()
    conn.commit()  # ATTACH is refused inside a transaction
    conn.execute("PRAGMA locking_mode=EXCLUSIVE")  # for the attached input (see read_only_uri), then back
    try:
        conn.execute("ATTACH DATABASE ? AS source", (read_only_uri(db),))
    finally:
        conn.execute("PRAGMA main.locking_mode=NORMAL")
    try:
        renumber = " ".join(f"WHEN {int(a)} THEN {int(b)}" for a, b in targets.items())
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
    database.account(spans, targets)
