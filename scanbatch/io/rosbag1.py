"""ROS1 bag v2.0 files, read and written with rosbags.rosbag1 (uncompressed, bz2 or lz4 chunks)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import lz4.frame
from rosbags.rosbag1 import Reader as Bag1Reader
from rosbags.rosbag1 import ReaderError
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag1.reader import decompressors
from rosbags.typesys.msg import denormalize_msgtype

from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io.recording import ROSBAG1, Connection, Extra, RawMessage, Record, SourceInfo

MAGIC = b"#ROSBAG V"


def _ros1_name(msgtype: str) -> str:
    return denormalize_msgtype(msgtype) if "/msg/" in msgtype else msgtype


class Rosbag1Reader:
    """Reads a ROS1 bag: every connection first, then the messages in time order."""

    def __init__(self, path: Path) -> None:
        self._bag = Bag1Reader(path)
        try:
            self._bag.open()
        except (ReaderError, AssertionError, KeyError, ValueError, OSError) as err:
            raise DamagedInputError(f"{path}: unreadable ROS1 bag: {err or type(err).__name__}") from None
        names = {func: name for name, func in decompressors.items()}
        chunk = next(iter(self._bag.chunks.values()), None)
        compression = names.get(chunk.decompressor, "") if chunk else ""
        self.info = SourceInfo(
            family=ROSBAG1,
            path=str(path),
            compression="" if compression == "none" else compression,
            message_count=self._bag.message_count,
        )

    def records(self) -> Iterator[Record]:
        connections = {c.id: _connection(c) for c in self._bag.connections}
        yield from connections.values()
        try:
            for conn, timestamp, data in self._bag.messages():
                yield RawMessage(connections[conn.id], timestamp, timestamp, data)
        except (ReaderError, AssertionError, KeyError, ValueError, OSError) as err:
            raise DamagedInputError(f"{self.info.path}: damaged ROS1 bag: {err or type(err).__name__}") from None

    def close(self) -> None:
        self._bag.close()


def _connection(conn) -> Connection:
    metadata: dict[str, str] = {}
    if conn.ext.callerid is not None:
        metadata["callerid"] = conn.ext.callerid
    if conn.ext.latching is not None:
        metadata["latching"] = str(conn.ext.latching)
    return Connection(
        id=conn.id,
        topic=conn.topic,
        msgtype=_ros1_name(conn.msgtype),
        encoding="ros1",
        msgdef=conn.msgdef.data,
        schema_encoding="ros1msg",
        digest=conn.digest,
        metadata=metadata,
        native=conn,
    )


def ros_lz4_compress(data: bytes) -> bytes:
    """lz4 frames as ``rosbag record --lz4`` (roslz4) writes them: 1 MB independent blocks, a content
    checksum and no content size. ROS1's own readers refuse lz4's default frames (linked 64 KB blocks
    with a content size), which is what rosbags writes."""
    return lz4.frame.compress(
        data,
        block_size=lz4.frame.BLOCKSIZE_MAX1MB,
        block_linked=False,
        content_checksum=True,
        store_size=False,
    )


class Rosbag1Writer:
    """Writes a ROS1 bag with the input's chunk compression."""

    def __init__(self, path: Path, source: SourceInfo) -> None:
        self._bag = Bag1Writer(path)
        if source.family == ROSBAG1 and source.compression in ("bz2", "lz4"):
            self._bag.set_compression(Bag1Writer.CompressionFormat[source.compression.upper()])
            if source.compression == "lz4":
                self._bag.compressor = ros_lz4_compress
        self._bag.open()

    def add_connection(self, like: Connection, topic: str):
        if like.encoding != "ros1":
            raise ScanbatchError(
                f"{like.topic} holds {like.encoding} messages; a ROS1 bag holds ros1 messages only "
                "(converting between ROS 2 and ROS1 serialisation is not supported)"
            )
        latching = like.metadata.get("latching")
        return self._bag.add_connection(
            topic,
            _ros2_name(like.msgtype),
            msgdef=like.msgdef,
            md5sum=like.digest or _md5_from_definition(like),
            callerid=like.metadata.get("callerid"),
            latching=int(latching) if latching not in (None, "") else None,
        )

    def write(self, handle, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._bag.write(handle, log_time, data)

    def copy_extra(self, extra: Extra) -> None:
        """ROS1 bags have no attachments or metadata records."""

    def copy_chunk(self, chunk) -> bool:
        return False

    def close(self) -> None:
        self._bag.close()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self._bag.abort()


def _ros2_name(msgtype: str) -> str:
    """rosbags' writer wants the ROS 2 spelling (it writes the ROS1 one to the bag)."""
    if "/msg/" in msgtype:
        return msgtype
    package, _, name = msgtype.rpartition("/")
    return f"{package}/msg/{name}"


def _md5_from_definition(like: Connection) -> str:
    """An MCAP ros1 channel carries no md5sum unless its metadata has one: compute it from the schema."""
    if md5 := like.metadata.get("md5sum"):
        return md5
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore

    store = Typestore()
    try:
        store.register(get_types_from_msg(like.msgdef, _ros2_name(like.msgtype)))
        return store.generate_msgdef(_ros2_name(like.msgtype))[1]
    except Exception as err:
        raise ScanbatchError(f"{like.topic}: cannot compute the ROS1 md5sum of {like.msgtype}: {err}") from None
