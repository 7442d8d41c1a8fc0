"""Messages of the topics a chain follows beside its scans (``when`` conditions, recorded parameter changes),
decoded with rosbags from the recording's own definition.

Each connection is looked at once: its definition parsed (the types it names but leaves out, ROS1's ``time``,
taken from rosbags' standard store of its encoding), a field path resolved and its kind known; then each message
is deserialised. A connection without a definition is read with the standard store, when that knows its type;
so is one whose definition rosbags cannot parse.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from scanbatch.errors import ScanbatchError

if TYPE_CHECKING:
    from scanbatch.io import Connection

_BASE, _NAME = 1, 2  # rosbags' Nodetype: a base type, a nested message (3 and 4 are arrays and sequences)
_KINDS = {
    "bool": "bool",
    "string": "string",
    "float32": "float",
    "float64": "float",
    **{name: "int" for name in ("byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32")},
    **{name: "int" for name in ("int64", "uint64")},
}


def ros2_name(msgtype: str) -> str:
    """``pkg/Type`` as rosbags names it, ``pkg/msg/Type`` (a name that already has its middle part stays)."""
    parts = msgtype.strip("/").split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else "/".join(parts)


class MessageReader:
    """Deserialises the messages of one connection (ValueError for a payload that does not decode)."""

    def __init__(self, connection: Connection) -> None:
        if connection.encoding not in ("ros1", "cdr"):
            raise ScanbatchError(
                f"{connection.topic}: its messages are {connection.encoding or 'of no known encoding'}; "
                "scanbatch reads ros1 and cdr messages"
            )
        self.topic = connection.topic
        self.name = ros2_name(connection.msgtype)
        self.ros1 = connection.encoding == "ros1"
        self.store = _store_for(connection, self.name, self.ros1)

    def __call__(self, data: bytes) -> Any:
        try:
            if self.ros1:
                return self.store.deserialize_ros1(data, self.name)
            return self.store.deserialize_cdr(data, self.name)
        except Exception as err:  # rosbags' deserialisers raise their own kinds
            raise ValueError(f"does not decode as {self.name} ({err})") from None

    def fields(self, name: str | None = None) -> list[tuple[str, tuple[int, Any]]]:
        """The fields of ``name`` (default: the connection's type) as rosbags lists them: (name, (kind, spec))."""
        return list(self.store.fielddefs[name or self.name][1])


@dataclass(frozen=True)
class FieldReader:
    """Reads one scalar field of a connection's messages: ``kind`` is bool, int, float or string (``float32``:
    a float32 field, whose values a test compares in float32)."""

    read: Callable[[bytes], Any]
    kind: str
    float32: bool = False

    def __call__(self, data: bytes) -> Any:
        return self.read(data)


def field_reader(connection: Connection, path: tuple[str, ...], what: str) -> FieldReader:
    """The reader of ``path`` (``('pose', 'position', 'x')``) in ``connection``'s messages; ``what`` begins the
    errors (a field that is not there, or not a single bool, number or string)."""
    try:
        messages = MessageReader(connection)
    except ScanbatchError as err:
        raise ScanbatchError(f"{what}: {str(err).removeprefix(f'{connection.topic}: ')}") from None
    name = messages.name
    base = None
    for depth, part in enumerate(path):
        fields = dict(messages.fields(name))
        if part not in fields:
            have = ", ".join(fields) or "none"
            raise ScanbatchError(f"{what}: {'.'.join(path[: depth + 1])} is not a field of {name} (it has {have})")
        kind, spec = fields[part]
        last = depth == len(path) - 1
        if kind == _NAME and not last:
            name = spec
        elif kind == _BASE and last and spec[0] in _KINDS:
            base = spec[0]
        else:
            what_it_is = "a message" if kind == _NAME else "an array" if kind in (3, 4) else f"a {spec[0]}"
            raise ScanbatchError(
                f"{what}: {'.'.join(path[: depth + 1])} of {messages.name} is {what_it_is}; a condition reads a "
                "single bool, number or string"
            )
    assert base is not None

    def read(data: bytes) -> Any:
        value = messages(data)
        for part in path:
            value = getattr(value, part)
        return value

    return FieldReader(read, _KINDS[base], base == "float32")


def _store_for(connection: Connection, name: str, ros1: bool) -> Any:
    standard = _standard_store(ros1)
    if connection.msgdef.strip():
        try:
            return _own_store(connection.msgdef, connection.schema_encoding, ros1, name)
        except Exception as err:  # rosbags' parsers raise their own kinds
            if name not in standard.fielddefs:
                raise ScanbatchError(
                    f"{connection.topic}: its {connection.msgtype} definition does not parse ({err})"
                ) from None
    elif name not in standard.fielddefs:
        raise ScanbatchError(f"{connection.topic}: the recording has no definition of {connection.msgtype}")
    return standard


@functools.lru_cache(maxsize=4)
def _standard_store(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)


@functools.lru_cache(maxsize=64)
def _own_store(definition: str, schema_encoding: str, ros1: bool, name: str) -> Any:
    """A typestore of a recording's own definition of ``name``; the types it names but leaves out come from the
    standard store."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)  # a new store (it holds only builtin_interfaces' Time and Duration)
    store.register(
        get_types_from_idl(definition) if schema_encoding == "ros2idl" else get_types_from_msg(definition, name)
    )
    if name not in store.fielddefs:
        raise ValueError(f"it defines no {name}")
    standard = _standard_store(ros1)
    while missing := _undefined(store):
        unknown = missing - standard.fielddefs.keys()
        if unknown:
            raise ValueError(f"it uses types it does not define ({', '.join(sorted(unknown))})")
        store.register({n: standard.fielddefs[n] for n in missing})
    return store


def _undefined(store: Any) -> set[str]:
    """The message types the fields of ``store`` name that it does not define."""
    named: set[str] = set()
    for _, fields in list(store.fielddefs.values()):
        for _, (kind, spec) in fields:
            if kind == _NAME:
                named.add(spec)
            elif kind in (3, 4) and spec[0][0] == _NAME:
                named.add(spec[0][1])
    return named - store.fielddefs.keys()
