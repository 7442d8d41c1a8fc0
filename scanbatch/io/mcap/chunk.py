"""One MCAP chunk as the reader yields it (its record, message indexes and, on demand, its checked content),
and an MCAP connection's native form: what the writer needs to copy a chunk whole."""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field

from mcap.records import Channel, MessageIndex, Schema
from mcap.records import Chunk as ChunkRecord

from scanbatch.errors import DamagedInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, inflate
from scanbatch.io.records import Chunk, Connection, Native, RawMessage

MESSAGE_OPCODE = 0x05
MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time


@dataclass(frozen=True)
class McapNative(Native):
    """An MCAP connection as its file stores it: the channel record and its schema (None: schema id 0)."""

    channel: Channel
    schema: Schema | None


@dataclass
class McapChunk(Chunk):
    """One input chunk: the record as read, its message indexes, and (on demand) its content."""

    record: ChunkRecord
    indexes: list[MessageIndex]
    path: str
    connections: dict[int, Connection]  # the reader's, by channel id
    max_chunk: int = DEFAULT_MAX_CHUNK  # --max-chunk-size: the most a chunk may decompress to
    _content: bytes | None = field(default=None, repr=False)
    _checked: bool = False  # its content decompressed and checked out (it may have been released since)

    @property
    def channel_ids(self) -> frozenset[int]:
        return frozenset(index.channel_id for index in self.indexes if index.records)

    @property
    def message_count(self) -> int:
        return sum(len(index.records) for index in self.indexes)

    @property
    def size(self) -> int:
        """Bytes this chunk holds in memory (its record, and its content once decompressed)."""
        return len(self.record.data) + (len(self._content) if self._content is not None else 0)

    def content(self) -> bytes:
        """The decompressed records, checked against the chunk's stated size and CRC (within --max-chunk-size)."""
        if self._content is None:
            record = self.record
            content = inflate(
                f"{self.path}: an MCAP chunk", record.compression, record.data, self.max_chunk, record.uncompressed_size
            )
            if record.uncompressed_crc and zlib.crc32(content) != record.uncompressed_crc:
                raise DamagedInputError(f"{self.path}: damaged MCAP chunk (a record fails its CRC check)")
            self._content, self._checked = content, True
        return self._content

    def validate(self) -> None:
        if not self._checked:
            self.content()

    def release(self) -> None:
        """Forget the decompressed content (a chunk queued to be copied needs only its record)."""
        self._content = None

    def messages(self) -> list[RawMessage]:
        """Every message of the chunk, in file order."""
        return self.messages_of(self.channel_ids)

    def messages_of(self, channel_ids: Iterable[int]) -> list[RawMessage]:
        """The messages of some channels, taken straight from their offsets in the chunk."""
        connections = self.connections
        wanted = set(channel_ids)
        entries = sorted(offset for index in self.indexes if index.channel_id in wanted for _, offset in index.records)
        if not entries:
            return []
        content = self.content()
        if entries[-1] > len(content) - MESSAGE_HEADER.size:
            raise DamagedInputError(f"{self.path}: message index points past the end of its chunk")
        out = []
        for offset in entries:
            opcode, length, channel, sequence, log_time, publish_time = MESSAGE_HEADER.unpack_from(content, offset)
            if opcode == MESSAGE_OPCODE and channel not in connections:
                raise DamagedInputError(f"{self.path}: a message of channel {channel}, which the file never defines")
            if opcode != MESSAGE_OPCODE or offset + 9 + length > len(content):
                raise DamagedInputError(f"{self.path}: message index points at no message of channel {channel}")
            data = content[offset + MESSAGE_HEADER.size : offset + 9 + length]
            out.append(RawMessage(connections[channel], log_time, publish_time, data, sequence))
        return out
