"""MCAP files (ros1 or cdr messages), read as a stream so stdin works, written with the mcap library."""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from scanbatch import __version__
from scanbatch.errors import DamagedInputError
from scanbatch.io.recording import MCAP, ROSBAG1, Connection, Extra, RawMessage, Record, SourceInfo

MAGIC = b"\x89MCAP0\r\n"
LIBRARY = f"scanbatch {__version__}"
_SCHEMA_ENCODING = {"ros1": "ros1msg", "cdr": "ros2msg"}


class McapReader:
    """Reads every record of an MCAP file or stream in file order."""

    def __init__(self, stream: IO[bytes], path: str) -> None:
        self._stream = stream
        self._path = path
        self.info = SourceInfo(family=MCAP, path=path, compression=_first_chunk_compression(stream))
        self._reader = StreamReader(stream, emit_chunks=True)
        self._records = self._reader.records
        header = self._next_record()
        if not isinstance(header, Header):
            raise DamagedInputError(f"{path}: MCAP does not start with a header record")
        self.info.profile = header.profile

    def _next_record(self) -> Any:
        try:
            return next(self._records)
        except StopIteration:
            return None
        except (McapError, struct.error, EOFError, ValueError) as err:
            raise DamagedInputError(f"{self._path}: unreadable MCAP data: {err or type(err).__name__}") from None

    def records(self) -> Iterator[Record]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Connection] = {}
        while (record := self._next_record()) is not None:
            inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
            for item in inner:
                if isinstance(item, Message):
                    connection = channels.get(item.channel_id)
                    if connection is None:
                        raise DamagedInputError(
                            f"{self._path}: message on channel {item.channel_id}, which was never defined"
                        )
                    yield RawMessage(connection, item.log_time, item.publish_time, item.data, item.sequence)
                elif isinstance(item, Schema):
                    schemas[item.id] = item
                elif isinstance(item, Channel):
                    if item.id not in channels:
                        channels[item.id] = _connection(item, schemas.get(item.schema_id))
                        yield channels[item.id]
                elif isinstance(item, Attachment):
                    yield Extra(MCAP, "attachment", item)
                elif isinstance(item, Metadata):
                    yield Extra(MCAP, "metadata", item)

    def close(self) -> None:
        self._stream.close()


def _connection(channel: Channel, schema: Schema | None) -> Connection:
    return Connection(
        id=channel.id,
        topic=channel.topic,
        msgtype=schema.name if schema else "",
        encoding=channel.message_encoding,
        msgdef=schema.data.decode("utf-8", "replace") if schema else "",
        schema_encoding=schema.encoding if schema else "",
        metadata=dict(channel.metadata),
        native=(channel, schema),
    )


def _first_chunk_compression(stream: IO[bytes]) -> str:
    """The first chunk's compression, so the output compresses like the input ('zstd' for pipes)."""
    if not stream.seekable():
        return "zstd"
    start = stream.tell()
    try:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                return record.compression
        return "zstd"
    except Exception:  # damage is reported by the real pass
        return "zstd"
    finally:
        stream.seek(start)


class _CountingStream:
    """A write-only stream that knows its position: the mcap writer asks ``tell()``, pipes can't."""

    def __init__(self, raw: IO[bytes]) -> None:
        self._raw = raw
        self._count = 0

    def write(self, data: bytes) -> int:
        self._raw.write(data)
        self._count += len(data)
        return len(data)

    def tell(self) -> int:
        return self._count

    def flush(self) -> None:
        self._raw.flush()


class McapFileWriter:
    """Writes an MCAP file: connections become channels (their schema deduplicated)."""

    def __init__(self, stream: IO[bytes], source: SourceInfo, owns_stream: bool) -> None:
        self._stream = stream
        self._owns_stream = owns_stream
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
        self._writer = McapWriter(
            _CountingStream(stream),
            compression=compression.get(source.compression, CompressionType.ZSTD),
        )
        profile = source.profile or ("ros1" if source.family == ROSBAG1 else "ros2")
        self._writer.start(profile=profile, library=LIBRARY)
        self._schemas: dict[tuple[str, str, bytes], int] = {}

    def add_connection(self, like: Connection, topic: str) -> int:
        if isinstance(like.native, tuple) and isinstance(like.native[0], Channel):
            channel, schema = like.native
            schema_key = (schema.name, schema.encoding, schema.data) if schema else None
            encoding, metadata = channel.message_encoding, dict(channel.metadata)
        else:
            schema_encoding = like.schema_encoding or _SCHEMA_ENCODING.get(like.encoding, "")
            schema_key = (like.msgtype, schema_encoding, like.msgdef.encode())
            encoding, metadata = like.encoding, dict(like.metadata)
        schema_id = 0
        if schema_key is not None:
            if schema_key not in self._schemas:
                self._schemas[schema_key] = self._writer.register_schema(*schema_key)
            schema_id = self._schemas[schema_key]
        return self._writer.register_channel(topic, encoding, schema_id, metadata)

    def write(self, handle: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._writer.add_message(handle, log_time, data, publish_time, sequence)

    def copy_extra(self, extra: Extra) -> None:
        if extra.family != MCAP:
            return
        record = extra.native
        if extra.kind == "attachment":
            self._writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
        elif extra.kind == "metadata":
            self._writer.add_metadata(record.name, dict(record.metadata))

    def close(self) -> None:
        self._writer.finish()
        self._stream.flush()
        if self._owns_stream:
            self._stream.close()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            if self._owns_stream:
                self._stream.close()
            else:
                self._stream.flush()
