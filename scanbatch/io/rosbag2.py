"""ROS 2 bag directories (sqlite3 or mcap storage), read and written with rosbags.rosbag2."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import apsw
import yaml
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import ReaderError, StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v8, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from scanbatch.errors import DamagedInputError, ScanbatchError
from scanbatch.io.recording import ROSBAG2, Connection, DamageLog, Extra, RawMessage, Record, SourceInfo, WriteEach

_SCHEMA_ENCODING = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
_READ_ERRORS = (ReaderError, AssertionError, KeyError, ValueError, TypeError, OSError, yaml.YAMLError, apsw.Error)
STORAGE_SUFFIXES = {".db3": "sqlite3", ".mcap": "mcap"}


def bag_metadata(directory: Path) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml."""
    path = directory / "metadata.yaml"
    try:
        info = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, TypeError, KeyError) as err:
        raise DamagedInputError(f"{path}: not a readable rosbag2 metadata.yaml ({err})") from None
    if not isinstance(info, dict):
        raise DamagedInputError(f"{path}: rosbag2_bagfile_information is not a mapping")
    return info


def storage_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())


class Rosbag2Reader:
    """Reads a ROS 2 bag directory: every connection first, then the messages.

    When metadata.yaml is missing or does not match the files beside it, the storage files are read
    on their own (rosbags reads a .db3 or .mcap without its metadata), with a damage note.
    """

    def __init__(self, directory: Path, strict: bool = False) -> None:
        self.damage = DamageLog(str(directory), strict)
        meta: dict = {}
        try:
            meta = bag_metadata(directory)
            bags = [self._open(directory)]
        except DamagedInputError as err:
            files = storage_files(directory)
            if not files:
                raise DamagedInputError(f"{err}; and no .db3 or .mcap storage file is there to read") from None
            self.damage.note(
                str(err).removeprefix(f"{directory}: "),
                f"read {', '.join(f.name for f in files)} on their own (`ros2 bag reindex {directory}` rebuilds "
                "metadata.yaml)",
                lost=False,
            )
            bags = [self._open(f) for f in files]
        self._bags = bags
        storage = meta.get("storage_identifier") or STORAGE_SUFFIXES[_first_file(directory, bags).suffix]
        self.info = SourceInfo(
            family=ROSBAG2,
            path=str(directory),
            storage=str(storage),
            compression=bags[0].compression_format or "",
            compression_mode=bags[0].compression_mode or "",
            custom_data=dict(meta.get("custom_data") or {}),
            message_count=sum(b.message_count for b in bags),
        )

    @staticmethod
    def _open(path: Path) -> Bag2Reader:
        try:
            bag = Bag2Reader(path)
            bag.open()
        except _READ_ERRORS as err:
            raise DamagedInputError(f"{path}: {_explain(err)}") from None
        return bag

    def records(self) -> Iterator[Record]:
        merged: dict[tuple[str, str], Connection] = {}  # storage files read on their own number topics anew
        per_bag = []
        for bag in self._bags:
            mapping = {}
            for conn in bag.connections:
                key = (conn.topic, conn.msgtype)
                if key not in merged:
                    merged[key] = _connection(conn, len(merged) + 1)
                    yield merged[key]
                mapping[conn.id] = merged[key]
            per_bag.append(mapping)
        for bag, mapping in zip(self._bags, per_bag, strict=True):
            try:
                for conn, timestamp, data in bag.messages():
                    yield RawMessage(mapping[conn.id], timestamp, timestamp, data)
            except _READ_ERRORS as err:
                self.damage.note(f"{bag.path}: {_explain(err)}", "the messages before the damage were read", True)

    def close(self) -> None:
        for bag in self._bags:
            with contextlib.suppress(Exception):
                bag.close()


def _first_file(directory: Path, bags: list[Bag2Reader]) -> Path:
    files = storage_files(directory)
    return files[0] if files else Path(str(bags[0].path))


def _explain(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    if "locked" in text:
        return f"{text} (another process holds the database: is a recorder still running?)"
    if isinstance(err, apsw.Error) or "malformed" in text or "not a database" in text:
        return f"the SQLite database is damaged ({text}); `sqlite3 FILE .recover` may rescue what is left"
    return text


def _connection(conn, connection_id: int) -> Connection:
    return Connection(
        id=connection_id,
        topic=conn.topic,
        msgtype=conn.msgtype,
        encoding=conn.ext.serialization_format,
        msgdef=conn.msgdef.data,
        schema_encoding=_SCHEMA_ENCODING.get(conn.msgdef.format, ""),
        digest=conn.digest,
        metadata={"offered_qos_profiles": dump_qos_v8(conn.ext.offered_qos_profiles)},
        native=conn,
    )


class Rosbag2Writer(WriteEach):
    """Writes a ROS 2 bag directory with the input's storage and compression (or ``storage``)."""

    def __init__(self, directory: Path, source: SourceInfo, storage: str) -> None:
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        self._bag = Bag2Writer(directory, version=Bag2Writer.VERSION_LATEST, storage_plugin=plugin)
        if source.family == ROSBAG2 and source.compression_mode:
            self._bag.set_compression(CompressionMode[source.compression_mode.upper()], CompressionFormat.ZSTD)
        for key, value in source.custom_data.items():
            self._bag.set_custom_data(str(key), str(value))
        self._bag.open()

    def add_connection(self, like: Connection, topic: str):
        if like.encoding != "cdr":
            raise ScanbatchError(
                f"{like.topic} holds {like.encoding} messages; a ROS 2 bag holds cdr messages only "
                "(converting between ROS1 and ROS 2 serialisation is not supported)"
            )
        msgdef, rihs01 = _definition(like)
        if like.native is not None and hasattr(like.native, "ext"):
            qos = like.native.ext.offered_qos_profiles
        else:
            qos = parse_qos(like.metadata.get("offered_qos_profiles") or [])
        return self._bag.add_connection(topic, like.msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=qos)

    def write(self, handle, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> None:
        self._bag.write(handle, log_time, data)

    def copy_extra(self, extra: Extra) -> None:
        """ROS 2 bags keep no attachments or metadata records."""

    def copy_chunk(self, chunk) -> bool:
        return False

    def close(self) -> None:
        self._bag.close()

    def abort(self) -> None:
        storage = self._bag.storage
        if storage is not None:
            with contextlib.suppress(Exception):
                storage.abort()


def _definition(like: Connection) -> tuple[str, str]:
    """The message definition and RIHS01 hash rosbags' writer needs, derived when the input lacks them."""
    if like.msgdef and like.digest.startswith("RIHS01_"):
        return like.msgdef, like.digest
    try:
        if like.msgdef and like.schema_encoding in ("", "ros2msg"):
            store = Typestore()
            store.register(get_types_from_msg(like.msgdef, like.msgtype))
            return like.msgdef, store.hash_rihs01(like.msgtype)
        store = get_typestore(Stores.LATEST)
        return store.generate_msgdef(like.msgtype, ros_version=2)[0], store.hash_rihs01(like.msgtype)
    except Exception as err:
        raise ScanbatchError(f"{like.topic}: no usable message definition for {like.msgtype}: {err}") from None
