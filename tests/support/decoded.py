"""Every message of a recording decoded by rosbags (with mcap's reader for MCAP files), as plain values.

The independent reader of the conversion tests: a recording and its conversion decode to the same values,
field for field, whatever their encodings. Nothing here uses scanbatch. ``header.seq`` (ROS1 only) is left
out of the values, since ROS 2 has no place for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


@dataclass(frozen=True)
class Decoded:
    topic: str
    msgtype: str  # the ROS 2 spelling (pkg/msg/Type), whatever the recording's
    log_time: int
    value: Any  # nested dicts, lists and tuples of bytes (numbers bit for bit)


def decoded(path: Path) -> list[Decoded]:
    """Every message of a recording, in log-time order (ties by topic, then by value)."""
    if path.is_file() and path.read_bytes()[:5] == b"\x89MCAP":
        out = list(_mcap(path))
    else:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            out = [
                Decoded(c.topic, c.msgtype, t, plain(reader.deserialize(d, c.msgtype))) for c, t, d in reader.messages()
            ]
    return sorted(out, key=lambda m: (m.log_time, m.topic, repr(m.value)))


def _mcap(path: Path):
    stores: dict[int, Any] = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            name = _ros2_name(schema.name)
            if schema.id not in stores:
                store = get_typestore(Stores.EMPTY)
                store.register(get_types_from_msg(schema.data.decode(), name))
                stores[schema.id] = store
            store = stores[schema.id]
            if channel.message_encoding == "ros1":
                value = store.deserialize_ros1(message.data, name)
            else:
                value = store.deserialize_cdr(message.data, name)
            yield Decoded(channel.topic, name, message.log_time, plain(value))


def _ros2_name(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def plain(value: Any) -> Any:
    """A rosbags message as plain values: fields by name (a Header without its seq), arrays as their bytes."""
    if isinstance(value, np.ndarray):
        return (str(value.dtype), value.tobytes())
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, float):
        return np.float64(value).tobytes()
    if hasattr(value, "__dataclass_fields__"):
        fields = {name: plain(getattr(value, name)) for name in value.__dataclass_fields__ if name != "__msgtype__"}
        if {"stamp", "frame_id", "seq"} <= fields.keys():
            del fields["seq"]
        return fields
    return value
