"""Recordings: detect the family of an input from its content, open readers and writers."""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path
from typing import BinaryIO

from scanbatch.errors import ScanbatchError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK
from scanbatch.io.recording import (
    FAMILIES,
    MCAP,
    ROSBAG1,
    ROSBAG2,
    Connection,
    Extra,
    RawMessage,
    Reader,
    SourceInfo,
    Writer,
)

__all__ = [
    "FAMILIES",
    "MCAP",
    "ROSBAG1",
    "ROSBAG2",
    "STDIO",
    "Connection",
    "Extra",
    "RawMessage",
    "Reader",
    "SourceInfo",
    "Writer",
    "detect_input",
    "open_reader",
    "open_writer",
    "output_family",
    "reads_once",
]

STDIO = "-"
_SQLITE_MAGIC = b"SQLite format 3\x00"


def detect_input(path: str) -> tuple[str, Path]:
    """The family of the recording at ``path`` (from its bytes, not its name) and the path to open."""
    if path == STDIO:
        return MCAP, Path(STDIO)  # stdin: checked for the MCAP magic when opened
    target = Path(path)
    if not target.exists():
        raise ScanbatchError(f"{path}: no such file or directory")
    if target.is_dir():
        from scanbatch.io.folders import check_one_bag

        if not (target / "metadata.yaml").is_file():
            check_one_bag(target)
        return ROSBAG2, target
    if reads_once(path):
        return MCAP, target  # checked for the MCAP magic when opened, as stdin: a second open would find nothing
    head = _head(target)
    folder = Path(os.path.realpath(target)).parent  # a storage file's bag, also when it is named through a link
    if (folder / "metadata.yaml").is_file() and (head.startswith(_SQLITE_MAGIC) or _is_mcap(head)):
        return ROSBAG2, folder
    if _is_mcap(head):
        return MCAP, target
    if head.startswith(b"#ROSBAG V2.0\n"):
        return ROSBAG1, target
    if head.startswith(b"#ROSBAG V") or head.startswith(b"#ROSRECORD V"):
        version = head.split(b"\n", 1)[0].decode("ascii", "replace")
        raise UnreadableInputError(f"{path}: {version!r} is not supported; only ROS1 bag format 2.0 is")
    if head.startswith(_SQLITE_MAGIC):
        return ROSBAG2, target  # a .db3 without metadata.yaml beside it: that file is read on its own
    if not head:
        raise UnreadableInputError(f"{path}: empty file, not a recording")
    raise UnreadableInputError(f"{path}: not an MCAP file, ROS1 bag or ROS 2 bag")


def reads_once(path: str) -> bool:
    """Whether INPUT can be read only once, from start to end: stdin, a FIFO, ``<(...)``, a character device."""
    target = Path(path)
    return path == STDIO or (target.exists() and not target.is_file() and not target.is_dir())


class _Once(io.FileIO):
    """A FIFO or device opened for reading, which the readers must not seek (a device may seem to allow it)."""

    def seekable(self) -> bool:
        return False


def _head(path: Path) -> bytes:
    try:
        with path.open("rb") as stream:
            return stream.read(16)
    except OSError as err:
        raise ScanbatchError(f"{path}: cannot read: {err.strerror}") from None


def _is_mcap(head: bytes) -> bool:
    from scanbatch.io.mcap import MAGIC

    return head.startswith(MAGIC)


def open_reader(path: str, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> Reader:
    """Open the recording at ``path`` (``-`` reads an MCAP stream from stdin); ``strict``: damage is an error;
    ``max_chunk``: the most a chunk (or compressed message) may decompress to (see scanbatch.io.inflate)."""
    family, target = detect_input(path)
    try:
        if family == MCAP:
            from scanbatch.io.mcap import McapReader

            if path == STDIO:
                stream = sys.stdin.buffer
            elif reads_once(path):
                stream = io.BufferedReader(_Once(target, "rb"))
            else:
                stream = target.open("rb")
            return McapReader(stream, path, strict, max_chunk=max_chunk)
        if family == ROSBAG1:
            from scanbatch.io.rosbag1 import Rosbag1Reader

            return Rosbag1Reader(target, strict, max_chunk)
        from scanbatch.io.rosbag2 import open_rosbag2

        return open_rosbag2(target, strict, max_chunk)
    except PermissionError as err:
        raise ScanbatchError(f"{err.filename or path}: permission denied") from None


def output_family(path: str, override: str | None, stream: bool = False) -> str:
    """The family to write: ``override``, else by OUTPUT's extension (none: a ROS 2 bag directory; MCAP for
    ``-`` and for a ``stream``, a device or FIFO, unless its name ends in .bag)."""
    if override:
        return override
    suffix = Path(path).suffix.lower()
    if path == STDIO or (stream and suffix != ".bag"):
        return MCAP
    by_suffix = {".mcap": MCAP, ".bag": ROSBAG1, "": ROSBAG2}
    if suffix not in by_suffix:
        raise ScanbatchError(
            f"{path}: cannot tell the output format from {suffix!r}; "
            "use .mcap, .bag, no extension (ROS 2 bag directory) or --format"
        )
    return by_suffix[suffix]


def open_writer(
    target: Path | None,
    family: str,
    source: SourceInfo,
    storage: str | None = None,
    stream: BinaryIO | None = None,
    compression: str | None = None,
    profile: str | None = None,
) -> Writer:
    """A writer of ``family`` at ``target`` (None: an MCAP stream into ``stream``, a device or FIFO opened for
    it, else stdout). ``compression`` (none, lz4, zstd, bz2 as the family allows) recompresses what is copied
    where it differs; None: like the input. ``profile``: an MCAP header's (None: as the input's messages)."""
    if family == MCAP:
        from scanbatch.io.mcap_writer import McapFileWriter

        if target is None:
            if stream is not None:
                return McapFileWriter(stream, source, owns_stream=True, compression=compression, profile=profile)
            return McapFileWriter(
                sys.stdout.buffer, source, owns_stream=False, compression=compression, profile=profile
            )
        return McapFileWriter(target.open("wb"), source, owns_stream=True, compression=compression, profile=profile)
    if target is None:
        raise ScanbatchError("only MCAP can be written to stdout")
    if family == ROSBAG1:
        from scanbatch.io.rosbag1 import Rosbag1Writer

        return Rosbag1Writer(target, source, compression)
    if (storage or "mcap") == "mcap":
        from scanbatch.io.rosbag2_mcap import Rosbag2McapWriter

        return Rosbag2McapWriter(target, source, compression)
    from scanbatch.io.rosbag2 import Rosbag2Writer

    return Rosbag2Writer(target, source, "sqlite3", compression)
