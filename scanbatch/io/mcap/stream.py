"""The top-level records of an MCAP file or stream, one at a time, each with the offset it starts at.

What mcap's StreamReader does for the records outside chunks (with its record classes), plus what a
damaged file needs: the offset of every record (where a cut-off file stops being readable), a chunk
record too large to hold skipped without reading it into memory, and a zero-filled tail (the blocks a
file system allocated before the recorder lost power) recognised at its first byte instead of being
walked through nine bytes at a time as records of opcode 0.
"""

from __future__ import annotations

import io
import struct
from typing import IO, Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from scanbatch.io.magic import MCAP_MAGIC

_PREFIX = struct.Struct("<BQ")
_READERS: dict[int, Any] = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE: Message.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.METADATA: Metadata.read,
    Opcode.METADATA_INDEX: MetadataIndex.read,
    Opcode.SUMMARY_OFFSET: SummaryOffset.read,
    Opcode.DATA_END: DataEnd.read,
}


def _message_index(data: ReadDataStream) -> MessageIndex:
    """A message index record, its (log time, offset) entries read at once: the mcap library reads each number
    on its own, which costs more than decompressing the chunk the index is for."""
    channel_id = data.read2()
    length = data.read4()
    if length % 16:
        raise McapError(f"a message index of {length} bytes, not whole (log time, offset) entries")
    entries = np.frombuffer(data.read(length), "<u8").tolist()
    return MessageIndex(channel_id, list(zip(entries[0::2], entries[1::2], strict=True)))


_READERS[Opcode.MESSAGE_INDEX] = _message_index


class ZeroFilled(McapError):
    """The file holds zeros where the next record should start."""


class Oversized(McapError):
    """A chunk record larger than the reader may hold; it was skipped (``offset``, ``length``)."""

    def __init__(self, offset: int, length: int) -> None:
        super().__init__(f"a chunk record of {length} bytes at byte {offset}")
        self.offset, self.length = offset, length


class McapRecords:
    """Reads the records after the magic; ``next()`` returns None after the footer (and the closing magic).

    A record longer than ``size_limit`` (the file's size: no record is larger) is a damaged length; a chunk
    longer than ``chunk_limit`` is skipped and raised as Oversized, after which reading can go on.
    """

    def __init__(self, stream: IO[bytes], size_limit: int, chunk_limit: int) -> None:
        self._stream = stream
        self._data = ReadDataStream(stream)
        self._size_limit = size_limit
        self._chunk_limit = chunk_limit
        self._done = False
        self._skipped = 0  # bytes passed over by seeking, which the data stream did not count
        self._opcode: bytes | None = None  # the next record's opcode, read ahead by peek_opcode
        if self._data.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise McapError("not an MCAP file (no magic)")

    @property
    def offset(self) -> int:
        """Bytes consumed so far: the offset of the next record."""
        return self._data.count + self._skipped - (self._opcode is not None)

    def peek_opcode(self) -> int | None:
        """The next record's opcode, without reading the record (None at the end, or where the file ends)."""
        if self._done:
            return None
        if self._opcode is None:
            try:
                self._opcode = self._data.read(1)
            except EndOfFile:
                return None
        return self._opcode[0]

    def next(self) -> Any:
        """The next record (unknown opcodes are skipped); None at the end; EndOfFile when cut off."""
        while not self._done:
            start = self.offset
            head, self._opcode = self._opcode or self._data.read(1), None
            if head == b"\x00":
                raise ZeroFilled(f"zeros at byte {start}")
            opcode = head[0]
            length = self._data.read8()
            if length > self._size_limit:
                raise EndOfFile()  # longer than the file: a damaged or cut-off record
            if opcode == Opcode.CHUNK and length > self._chunk_limit:
                self._skip(length)
                raise Oversized(start, length)
            reader = _READERS.get(opcode)
            if reader is None:
                self._skip(length)
                continue
            body = self._data.count
            record = reader(self._data, length) if opcode == Opcode.MESSAGE else reader(self._data)
            padding = length - (self._data.count - body)
            if padding < 0:
                raise EndOfFile()  # a record whose fields run past its stated length
            self._skip(padding)
            if opcode == Opcode.FOOTER:
                self._done = True
                if self._data.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise McapError("the footer is not followed by the closing magic")
            return record
        return None

    def _skip(self, length: int) -> None:
        """Pass over ``length`` bytes: a seek in a file, reads of 1 MiB at most in a stream."""
        if length and self._stream.seekable():
            position = self._stream.tell()
            end = self._stream.seek(0, io.SEEK_END)
            if position + length > end:
                raise EndOfFile()
            self._stream.seek(position + length)
            self._skipped += length
            return
        while length:
            length -= len(self._data.read(min(length, 1 << 20)))
