"""MCAP files and streams: scanbatch's own reader (chunks whole, only scans unpacked) and writer.

This module is what the family table (scanbatch.io.families) needs: the magic, and openers that import the
reader and writer only when they are used.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import BinaryIO

from scanbatch.io.magic import MCAP_MAGIC
from scanbatch.io.records import STDIO, Reader, SourceInfo, Writer


def detect(path: Path, head: bytes | None) -> Path | None:
    """An MCAP file is told by its magic."""
    return path if head is not None and head.startswith(MCAP_MAGIC) else None


class _Once(io.FileIO):
    """A FIFO or device opened for reading, which the reader must not seek (a device may seem to allow it)."""

    def seekable(self) -> bool:
        return False


def open_reader(path: str, target: Path, strict: bool, max_chunk: int, once: bool) -> Reader:
    """``path`` as given (``-``: stdin), ``target`` to open; ``once``: a FIFO or device, read from start to end."""
    from scanbatch.io.mcap.reader import McapReader

    if path == STDIO:
        stream: BinaryIO = sys.stdin.buffer
    elif once:
        stream = io.BufferedReader(_Once(target, "rb"))
    else:
        stream = target.open("rb")
    return McapReader(stream, path, strict, max_chunk=max_chunk)


def open_writer(
    target: Path | None, source: SourceInfo, storage: str | None, stream: BinaryIO | None, compression: str | None
) -> Writer:
    """An MCAP file at ``target``, or (None) a stream into ``stream`` (a device or FIFO opened for it), else
    into stdout."""
    from scanbatch.io.mcap.writer import McapFileWriter

    if target is not None:
        return McapFileWriter(target.open("wb"), source, owns_stream=True, compression=compression)
    if stream is not None:
        return McapFileWriter(stream, source, owns_stream=True, compression=compression)
    return McapFileWriter(sys.stdout.buffer, source, owns_stream=False, compression=compression)
