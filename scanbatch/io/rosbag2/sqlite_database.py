"""The .db3 a ROS 2 bag in sqlite3 storage is written to: rosbag2's schema version 4, and the rows scanbatch keeps
of it (schema, topics, definitions, counts and times for metadata.yaml)."""

from __future__ import annotations

import contextlib
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanbatch.io.rosbag2.metadata import VERSION

SCHEMA_VERSION = 4
SCHEMA = """
CREATE TABLE schema (schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata (id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    type TEXT NOT NULL,
    serialization_format TEXT NOT NULL,
    offered_qos_profiles TEXT NOT NULL,
    type_description_hash TEXT NOT NULL
);
CREATE TABLE message_definitions (
    id INTEGER PRIMARY KEY,
    topic_type TEXT NOT NULL,
    encoding TEXT NOT NULL,
    encoded_message_definition TEXT NOT NULL,
    type_description_hash TEXT NOT NULL
);
CREATE TABLE messages (
    id INTEGER PRIMARY KEY,
    topic_id INTEGER NOT NULL,
    timestamp INTEGER NOT NULL,
    data BLOB NOT NULL
);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""
DISTRO = "scanbatch"  # the schema table's ros_distro, as metadata.yaml's
_INSERT = "INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)"
Row = tuple[int, int, "bytes | np.ndarray"]  # topics.id, timestamp, payload


@dataclass
class BagDatabase:
    """The .db3 being written. Its own rows (schema, topics, definitions) are kept here too, so that they can go
    into a database that is started anew or adopted (a file copy of the input's); it is opened when first
    needed. Counts and times are kept for metadata.yaml, whoever stored the rows."""

    path: Path
    conn: sqlite3.Connection | None = None
    topics: list[tuple[int, str, str, str, str, str]] = field(default_factory=list)  # rows of the topics table
    definitions: list[tuple[str, str, str, str]] = field(default_factory=list)  # of message_definitions
    counts: dict[int, int] = field(default_factory=dict)  # topics.id -> messages
    first: int = 2**63 - 1  # ns
    last: int = 0

    def connection(self) -> sqlite3.Connection:
        """The database, created with its own rows if it does not exist yet."""
        if self.conn is None:
            conn = sqlite3.connect(self.path)
            conn.executescript(SCHEMA)
            self.conn = conn
            self.put_own_rows()
        return self.conn

    def put_own_rows(self) -> None:
        """(Re)write the schema, topics and definitions tables from what is kept here."""
        conn = self.connection()
        for table in ("schema", "topics", "message_definitions"):
            conn.execute(f"DELETE FROM {table}")
        conn.execute("INSERT INTO schema VALUES (?, ?)", (SCHEMA_VERSION, DISTRO))
        conn.executemany("INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)", self.topics)
        conn.executemany(
            "INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, type_description_hash)"
            " VALUES (?, ?, ?, ?)",
            self.definitions,
        )

    def add_topic(self, row: tuple[int, str, str, str, str, str], definition: tuple[str, str, str, str] | None) -> None:
        self.topics.append(row)
        self.counts[row[0]] = 0
        if definition is not None:
            self.definitions.append(definition)
        if self.conn is not None:
            self.conn.execute("INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)", row)
            if definition is not None:
                self.conn.execute(
                    "INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                    "type_description_hash) VALUES (?, ?, ?, ?)",
                    definition,
                )

    def insert(self, rows: list[Row]) -> None:
        """Store rows (one executemany: Python spends more per row than sqlite does storing it)."""
        self.connection().executemany(_INSERT, rows)
        counts = self.counts
        for topic_id, _, _ in rows:
            counts[topic_id] += 1
        times = [t for _, t, _ in rows]
        self.first, self.last = min(self.first, *times), max(self.last, *times)

    def account(self, spans: list[tuple[int, int, int, int]], targets: dict[int, int]) -> None:
        """Messages stored without ``insert`` (copied inside sqlite): ``spans`` of the input's topics.id, whose
        rows went to the topics ``targets`` maps them to."""
        for topic_id, count, first, last in spans:
            if topic_id in targets:
                self.counts[targets[topic_id]] += count
                self.first, self.last = min(self.first, first), max(self.last, last)

    def close(self, metadata: str) -> None:
        conn = self.connection()
        conn.execute("DELETE FROM metadata")  # an adopted input's own
        conn.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)", (VERSION, metadata))
        conn.commit()
        conn.execute("PRAGMA optimize")
        conn.close()
        self.conn = None

    def abort(self) -> None:
        if self.conn is not None:
            with contextlib.suppress(sqlite3.Error):
                self.conn.rollback()
            self.conn.close()
            self.conn = None
