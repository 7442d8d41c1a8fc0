"""ROS1 bag v2.0 files: scanbatch's own reader (record by record, chunks whole) and writer.

This module is what the family table (scanbatch.io.families) needs: the magic, and openers that import the
reader and writer only when they are used.
"""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO

from scanbatch.errors import UnreadableInputError
from scanbatch.io.magic import BAG1_MAGIC
from scanbatch.io.records import Reader, SourceInfo, Writer


def detect(path: Path, head: bytes | None) -> Path | None:
    """A ROS1 bag is told by its version line; other versions (1.2, ROSRECORD) are refused by name."""
    if head is None:
        return None
    if head.startswith(BAG1_MAGIC):
        return path
    if head.startswith(b"#ROSBAG V") or head.startswith(b"#ROSRECORD V"):
        version = head.split(b"\n", 1)[0].decode("ascii", "replace")
        raise UnreadableInputError(f"{path}: {version!r} is not supported; only ROS1 bag format 2.0 is")
    return None


def open_reader(path: str, target: Path, strict: bool, max_chunk: int, once: bool) -> Reader:
    from scanbatch.io.rosbag1.reader import Rosbag1Reader

    return Rosbag1Reader(target, strict, max_chunk)


def open_writer(
    target: Path | None, source: SourceInfo, storage: str | None, stream: BinaryIO | None, compression: str | None
) -> Writer:
    from scanbatch.io.rosbag1.writer import Rosbag1Writer

    assert target is not None  # the family table lets only MCAP write to a stream
    return Rosbag1Writer(target, source, compression)
