"""Which LaserScan definition a recording's scan topic carries, and how its scans are read when it is not the
standard one.

The fast codec (scanbatch.codec) reads payloads by fixed offsets, which holds only for the standard
``sensor_msgs/LaserScan`` fields in their standard order. A recording may carry another definition under
the same name (intensities before ranges, float64 ranges, an extra field): the name says nothing, the
fields do. So each scan connection's definition is compared, once, with the standard one of its encoding
(from its text when it plainly lists the standard fields, else field by field through rosbags' parser);
a connection whose definition differs gets a ``Transcoder``, which decodes each scan with rosbags from the
recording's own definition into the standard layout for the chain, and writes each filtered scan back in
the recording's own definition (every field the chain does not touch kept from the original message). A
definition that lacks a LaserScan field cannot be filtered: ``DefinitionError``, and its scans are copied.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np

from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection
from scanbatch.scan import GEOMETRY_FIELDS

SCAN = "sensor_msgs/msg/LaserScan"
# What a filter may change (beyond these, every field of the original message is written back as it was).
FILTERED_FIELDS = (*GEOMETRY_FIELDS, "ranges", "intensities")


class DefinitionError(ScanbatchError):
    """A scan topic whose definition cannot be filtered (it lacks a LaserScan field, or does not parse)."""


def transcoder_for(connection: Connection) -> Transcoder | None:
    """None when the fast codec reads this connection's scans (the standard definition, or none recorded);
    else the Transcoder for its own definition. DefinitionError when its scans cannot be filtered."""
    if not connection.msgdef.strip():
        return None  # nothing but the name to go on
    ros1 = connection.encoding == "ros1"
    if connection.schema_encoding != "ros2idl" and _plainly_standard(connection.msgdef, ros1):
        return None  # the usual case, told from the text (rosbags' parser and typestore cost a quarter second)
    standard = _standard_store(ros1)
    try:
        own = _own_store(connection.msgdef, connection.schema_encoding, ros1)
    except Exception as err:  # rosbags' parsers raise their own kinds
        raise DefinitionError(f"{connection.topic}: its LaserScan definition does not parse ({err})") from None
    if _shape(own, SCAN) == _shape(standard, SCAN):
        return None
    return Transcoder(connection, own, standard)


class Transcoder:
    """A scan topic of another LaserScan definition: its payloads to the standard layout and back."""

    def __init__(self, connection: Connection, own: Any, standard: Any) -> None:
        self.ros1 = connection.encoding == "ros1"
        self._own, self._standard = own, standard
        fields = {name for name, _ in own.fielddefs[SCAN][1]}
        header = dict(own.fielddefs[SCAN][1]).get("header")
        missing = [f for f in ("header", *FILTERED_FIELDS) if f not in fields]
        if header is not None and header[1] in own.fielddefs:
            header_fields = {name for name, _ in own.fielddefs[header[1]][1]}
            missing += [f"header.{f}" for f in ("stamp", "frame_id") if f not in header_fields]
        if missing:
            raise DefinitionError(
                f"{connection.topic}: its {connection.msgtype} definition lacks {', '.join(missing)}, so its scans "
                "cannot be filtered"
            )
        self.difference = _difference(own, standard)

    def _read(self, store: Any, data: bytes) -> Any:
        return store.deserialize_ros1(data, SCAN) if self.ros1 else store.deserialize_cdr(data, SCAN)

    def _write(self, store: Any, message: Any) -> bytes:
        return bytes(store.serialize_ros1(message, SCAN) if self.ros1 else store.serialize_cdr(message, SCAN))

    def to_standard(self, data: bytes) -> bytes:
        """A payload of the recording's definition as the standard LaserScan (ValueError if it does not decode)."""
        try:
            own = self._read(self._own, data)
            types = self._standard.types
            header = types["std_msgs/msg/Header"]
            stamp = types["builtin_interfaces/msg/Time"](
                sec=int(own.header.stamp.sec), nanosec=own.header.stamp.nanosec
            )
            extra = {"seq": int(getattr(own.header, "seq", 0))} if self.ros1 else {}
            values = {f: _as_standard(getattr(own, f)) for f in FILTERED_FIELDS}
            message = types[SCAN](header=header(stamp=stamp, frame_id=own.header.frame_id, **extra), **values)
            return self._write(self._standard, message)
        except Exception as err:  # a payload that does not match its definition
            raise ValueError(f"does not decode as its recorded definition ({err})") from None

    def from_standard(self, original: bytes, filtered: bytes) -> bytes:
        """The filtered scan in the recording's definition: the original message with the filtered fields."""
        own = self._read(self._own, original)
        scan = self._read(self._standard, filtered)
        changes = {f: _like(getattr(own, f), getattr(scan, f)) for f in FILTERED_FIELDS}
        return self._write(self._own, dataclasses.replace(own, **changes))


_STANDARD_TEXT = {
    "scan": (
        ("Header", "header"),
        *(("float32", f) for f in FILTERED_FIELDS[:7]),
        ("float32[]", "ranges"),
        ("float32[]", "intensities"),
    ),
    "ros1 header": (("uint32", "seq"), ("time", "stamp"), ("string", "frame_id")),
    "ros2 header": (("Time", "stamp"), ("string", "frame_id")),
    "time": (("int32", "sec"), ("uint32", "nanosec")),
}


@functools.lru_cache(maxsize=64)
def _plainly_standard(definition: str, ros1: bool) -> bool:
    """True when a .msg-style definition (with its dependencies after ``===`` lines, as ROS1 bags and MCAP
    schemas carry them) lists exactly the standard fields; False when it is not plainly so (then rosbags
    decides)."""
    sections: dict[str, tuple] = {}
    name = "scan"
    fields: list[tuple[str, str]] = []
    for raw in [*definition.splitlines(), "==="]:
        line = raw.split("#", 1)[0].strip()
        if line and set(line) == {"="}:
            sections[name] = tuple(fields)
            name, fields = "", []
        elif line.startswith("MSG:") and not fields:
            name = line[4:].strip().split("/")[-1]
        elif line and "=" not in line:  # a field (constants have '=')
            kind, field = [*line.split(), ""][:2]
            fields.append((kind.split("/")[-1] if kind.endswith(("Header", "Time")) else kind, field))
    header = sections.get("Header")
    if sections.get("scan") != _STANDARD_TEXT["scan"]:
        return False
    if ros1:
        return header == _STANDARD_TEXT["ros1 header"]
    return header == _STANDARD_TEXT["ros2 header"] and sections.get("Time") == _STANDARD_TEXT["time"]


def _as_standard(value: Any) -> Any:
    return np.asarray(value, np.float32) if isinstance(value, np.ndarray | list) else float(value)


def _like(template: Any, value: Any) -> Any:
    """``value`` in the type of the original field (a float64 array stays float64, an int stays int)."""
    if isinstance(template, np.ndarray):
        return np.asarray(value, template.dtype)
    if isinstance(template, list):
        return [type(template[0])(v) for v in value] if template else list(np.asarray(value).tolist())
    return type(template)(value)


def _shape(store: Any, name: str) -> tuple:
    """The fields of ``name`` with every nested type resolved: what fixes its serialisation."""
    out: list[tuple[Any, ...]] = []
    for field, (kind, spec) in store.fielddefs[name][1]:
        if kind == 2:  # a nested message
            out.append((field, _shape(store, spec)))
        elif kind in (3, 4) and spec[0][0] == 2:  # an array or sequence of messages
            out.append((field, kind, _shape(store, spec[0][1]), spec[1]))
        else:
            out.append((field, kind, spec))
    return tuple(out)


def _difference(own: Any, standard: Any) -> str:
    """A few words on how the definitions differ (for the warning)."""
    mine = [name for name, _ in own.fielddefs[SCAN][1]]
    theirs = [name for name, _ in standard.fielddefs[SCAN][1]]
    if sorted(mine) == sorted(theirs) and mine != theirs:
        return "its fields are in another order"
    extra = sorted(set(mine) - set(theirs))
    if extra:
        return f"it has fields the standard one has not ({', '.join(extra)})"
    return "its field types differ from the standard ones"


@functools.lru_cache(maxsize=2)
def _standard_store(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)


@functools.lru_cache(maxsize=32)
def _own_store(definition: str, schema_encoding: str, ros1: bool) -> Any:
    """A typestore of the recording's own definition; the types it names but leaves out (ROS1's ``time``) come
    from the standard store."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store: Any = get_typestore(Stores.EMPTY)  # its fielddefs are read as plain tuples here
    store.register(
        get_types_from_idl(definition) if schema_encoding == "ros2idl" else get_types_from_msg(definition, SCAN)
    )
    if SCAN not in store.fielddefs:
        raise ValueError(f"it defines no {SCAN}")
    standard = _standard_store(ros1)
    while missing := {
        spec if kind == 2 else spec[0][1]
        for _, fields in list(store.fielddefs.values())
        for _, (kind, spec) in fields
        if (kind == 2 and spec not in store.fielddefs)
        or (kind in (3, 4) and spec[0][0] == 2 and spec[0][1] not in store.fielddefs)
    }:
        unknown = missing - standard.fielddefs.keys()
        if unknown:
            raise ValueError(f"it uses types it does not define ({', '.join(sorted(unknown))})")
        store.register({name: standard.fielddefs[name] for name in missing})
    return store
