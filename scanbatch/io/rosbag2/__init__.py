"""ROS 2 bag directories: a metadata.yaml and storage files in mcap storage (read and written as MCAP) or sqlite3
storage (scanbatch's own sqlite3 storage reader and writer).

This module is what the family table (scanbatch.io.families) needs: how a bag is told (a folder, a storage
file inside one, a lone .db3), and openers that import the readers and writers only when they are used.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from scanbatch.io.magic import MCAP_MAGIC
from scanbatch.io.records import Reader, SourceInfo, Writer

SQLITE_MAGIC = b"SQLite format 3\x00"
STORAGES = ("mcap", "sqlite3")  # --storage; the first is the default


def detect(path: Path, head: bytes | None) -> Path | None:
    """A folder is one bag (with a metadata.yaml, or the storage files of one bag: see folders.check_one_bag);
    a lone sqlite3 file is read on its own."""
    if head is None:
        from scanbatch.io.rosbag2.folders import check_one_bag

        if not (path / "metadata.yaml").is_file():
            check_one_bag(path)
        return path
    return path if head.startswith(SQLITE_MAGIC) else None


def part_of(path: Path, head: bytes) -> Path | None:
    """The bag a storage file belongs to (a .db3 or .mcap with metadata.yaml beside it, also when it is named
    through a link): the whole bag is read."""
    folder = Path(os.path.realpath(path)).parent
    is_storage = head.startswith(SQLITE_MAGIC) or head.startswith(MCAP_MAGIC)
    return folder if is_storage and (folder / "metadata.yaml").is_file() else None


def open_reader(path: str, target: Path, strict: bool, max_chunk: int, once: bool) -> Reader:
    from scanbatch.io.rosbag2.reader import open_rosbag2

    return open_rosbag2(target, strict, max_chunk)


def open_writer(
    target: Path | None, source: SourceInfo, storage: str | None, stream: BinaryIO | None, compression: str | None
) -> Writer:
    """A bag directory at ``target`` in ``storage`` (None: mcap)."""
    assert target is not None  # the family table lets only MCAP write to a stream
    if (storage or STORAGES[0]) == "mcap":
        from scanbatch.io.rosbag2.mcap_storage import Rosbag2McapWriter

        return Rosbag2McapWriter(target, source, compression)
    from scanbatch.io.rosbag2.sqlite_writer import Sqlite3BagWriter

    return Sqlite3BagWriter(target, source, compression)
