"""Recordings: detect the family of an input from its content, open readers and writers (see families.py for
the table of families this dispatches on), and the path-safety helpers OUTPUT is written with.

Everything outside scanbatch.io imports io through this module. The path-safety names are loaded when first
used, so that importing this module stays cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from scanbatch.errors import ScanbatchError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, parse_size
from scanbatch.io.records import (
    FAMILIES,
    MCAP,
    ROSBAG1,
    ROSBAG2,
    STDIO,
    Chunk,
    Connection,
    DamageLog,
    Extra,
    Native,
    RawMessage,
    Reader,
    Record,
    SourceInfo,
    Summary,
    Table,
    TopicCount,
    Writer,
    check_promised,
)

if TYPE_CHECKING:
    from scanbatch.io.definitions import modern_laserscan
    from scanbatch.io.families import STREAMING, TABLE, Family, named_by, suffix_words
    from scanbatch.io.paths.atomic import atomic_output, remove_stale_temporaries
    from scanbatch.io.paths.destination import Destination, check_output, check_stdout, input_guards, stdout_guard

__all__ = [
    "DEFAULT_MAX_CHUNK",
    "FAMILIES",
    "MCAP",
    "ROSBAG1",
    "ROSBAG2",
    "STDIO",
    "STREAMING",
    "TABLE",
    "Chunk",
    "Connection",
    "DamageLog",
    "Destination",
    "Extra",
    "Family",
    "Native",
    "RawMessage",
    "Reader",
    "Record",
    "SourceInfo",
    "Summary",
    "Table",
    "TopicCount",
    "Writer",
    "atomic_output",
    "check_output",
    "check_promised",
    "check_stdout",
    "detect_input",
    "family_of",
    "format_size",
    "input_guards",
    "modern_laserscan",
    "named_by",
    "open_reader",
    "open_stream_reader",
    "open_writer",
    "output_family",
    "parse_size",
    "reads_once",
    "remove_stale_temporaries",
    "stdout_guard",
    "suffix_words",
]

_LAZY = {
    "STREAMING": "scanbatch.io.families",
    "TABLE": "scanbatch.io.families",
    "Family": "scanbatch.io.families",
    "named_by": "scanbatch.io.families",
    "suffix_words": "scanbatch.io.families",
    "modern_laserscan": "scanbatch.io.definitions",
    "atomic_output": "scanbatch.io.paths.atomic",
    "remove_stale_temporaries": "scanbatch.io.paths.atomic",
    "Destination": "scanbatch.io.paths.destination",
    "check_output": "scanbatch.io.paths.destination",
    "check_stdout": "scanbatch.io.paths.destination",
    "input_guards": "scanbatch.io.paths.destination",
    "stdout_guard": "scanbatch.io.paths.destination",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def family_of(name: str) -> Family:
    """The row of the family table for a family's name (mcap, rosbag1, rosbag2)."""
    from scanbatch.io.families import family

    return family(name)


def detect_input(path: str) -> tuple[str, Path]:
    """The family of the recording at ``path`` (from its bytes, not its name) and the path to open."""
    from scanbatch.io.families import STREAMING, TABLE, one_of

    if path == STDIO:
        return STREAMING.name, Path(STDIO)  # stdin: checked for its family's magic when opened
    target = Path(path)
    if not target.exists():
        raise ScanbatchError(f"{path}: no such file or directory")
    if target.is_dir():
        for family in TABLE:
            if (found := family.detect(target, None)) is not None:
                return family.name, found
        raise UnreadableInputError(f"{path}: a directory, not a recording")
    if reads_once(path):
        return STREAMING.name, target  # checked when opened, as stdin: a second open would find nothing
    head = _head(target)
    for family in TABLE:
        if family.part_of is not None and (whole := family.part_of(target, head)) is not None:
            return family.name, whole
    for family in TABLE:
        if (found := family.detect(target, head)) is not None:
            return family.name, found
    if not head:
        raise UnreadableInputError(f"{path}: empty file, not a recording")
    raise UnreadableInputError(f"{path}: not {one_of()}")


def reads_once(path: str) -> bool:
    """Whether INPUT can be read only once, from start to end: stdin, a FIFO, ``<(...)``, a character device."""
    target = Path(path)
    return path == STDIO or (target.exists() and not target.is_file() and not target.is_dir())


def _head(path: Path) -> bytes:
    try:
        with path.open("rb") as stream:
            return stream.read(16)
    except OSError as err:
        raise ScanbatchError(f"{path}: cannot read: {err.strerror}") from None


def open_reader(path: str, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> Reader:
    """Open the recording at ``path`` (``-`` reads an MCAP stream from stdin); ``strict``: damage is an error;
    ``max_chunk``: the most a chunk (or compressed message) may decompress to (see scanbatch.io.inflate).
    Use it as a context manager."""
    name, target = detect_input(path)
    try:
        return family_of(name).open_reader(path, target, strict, max_chunk, reads_once(path))
    except PermissionError as err:
        raise ScanbatchError(f"{err.filename or path}: permission denied") from None


def open_stream_reader(stream: BinaryIO, name: str, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> Reader:
    """Read the MCAP file already open for reading with seeks in ``stream`` (an object in object storage, read in
    ranges), named ``name`` in what it says."""
    from scanbatch.io.mcap.reader import McapReader

    return McapReader(stream, name, strict, max_chunk=max_chunk)


def output_family(path: str, override: str | None, stream: bool = False) -> str:
    """The family to write: ``override``, else by OUTPUT's extension (none: a ROS 2 bag directory; MCAP for
    ``-`` and for a ``stream``, a device or FIFO, unless its name is a file family's)."""
    from scanbatch.io.families import STREAMING, TABLE

    if override:
        return override
    suffix = Path(path).suffix.lower() if path != STDIO else ""
    named = next((f for f in TABLE if f.output_suffix == suffix), None)
    if path == STDIO or (stream and (named is None or not named.output_suffix)):
        return STREAMING.name  # a stream is no folder
    if named is None:
        names = ", ".join(f.output_suffix for f in TABLE if f.output_suffix)
        raise ScanbatchError(
            f"{path}: cannot tell the output format from {suffix!r}; "
            f"use {names}, no extension (ROS 2 bag directory) or --format"
        )
    return named.name


def open_writer(
    target: Path | None,
    family: str,
    source: SourceInfo,
    storage: str | None = None,
    stream: BinaryIO | None = None,
    compression: str | None = None,
) -> Writer:
    """A writer of ``family`` at ``target`` (None: a stream into ``stream``, a device or FIFO opened for it, else
    stdout). ``compression`` (none, lz4, zstd, bz2 as the family allows) recompresses what is copied where it
    differs; None: like the input. Use it as a context manager."""
    from scanbatch.io.families import STREAMING

    row = family_of(family)
    if target is None and not row.streams:
        raise ScanbatchError(f"only {STREAMING.label} can be written to stdout")
    return row.open_writer(target, source, storage, stream, compression)
