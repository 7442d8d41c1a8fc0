"""tf2_msgs/TFMessage (and ROS1 tf/tfMessage) payloads -> transform records, for ros1 and CDR.

TF topics carry a few hundred small messages per second at most, so a plain ``struct`` walk over
the payload is fast enough and needs no type store: every TransformStamped is a header, a child
frame id and seven float64 (translation x, y, z, rotation x, y, z, w).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from scanbatch.errors import DamagedInputError


class TransformRecord(NamedTuple):
    """One geometry_msgs/TransformStamped: the pose of ``child`` in ``parent`` at ``stamp_ns``."""

    parent: str
    child: str
    stamp_ns: int
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]  # x, y, z, w


class TfDecodeError(DamagedInputError):
    """A payload that is not a well-formed TFMessage."""


def decode_tf(data: bytes, encoding: str) -> list[TransformRecord]:
    """The transforms of one TFMessage payload (message encoding ``ros1`` or ``cdr``)."""
    try:
        if encoding == "ros1":
            return _decode_ros1(data)
        if encoding == "cdr":
            return _decode_cdr(data)
    except (struct.error, UnicodeDecodeError, IndexError) as err:
        raise TfDecodeError(f"malformed TFMessage ({len(data)} bytes): {err}") from None
    raise TfDecodeError(f"cannot decode TFMessage in message encoding {encoding!r}")


_SEVEN = struct.Struct("<7d")


def _decode_ros1(data: bytes) -> list[TransformRecord]:
    (count,) = struct.unpack_from("<I", data, 0)
    pos = 4
    out = []
    for _ in range(count):
        _seq, sec, nsec, size = struct.unpack_from("<IIII", data, pos)
        pos += 16
        parent = data[pos : pos + size].decode()
        pos += size
        (size,) = struct.unpack_from("<I", data, pos)
        pos += 4
        child = data[pos : pos + size].decode()
        pos += size
        values = _SEVEN.unpack_from(data, pos)
        pos += 56
        out.append(TransformRecord(parent, child, sec * 1_000_000_000 + nsec, values[:3], values[3:]))
    if pos != len(data):
        raise TfDecodeError(f"TFMessage of {len(data)} bytes has {len(data) - pos} trailing bytes")
    return out


def _decode_cdr(data: bytes) -> list[TransformRecord]:
    if data[1:2] not in (b"\x00", b"\x01") or data[0:1] != b"\x00":
        raise TfDecodeError(f"unsupported CDR encapsulation {data[:4].hex()}")
    order = "<" if data[1] == 1 else ">"
    body = memoryview(data)[4:]  # CDR alignment counts from the end of the encapsulation header
    u32, i32u32, seven = struct.Struct(order + "I"), struct.Struct(order + "iI"), struct.Struct(order + "7d")

    def string(pos: int) -> tuple[str, int]:
        pos = (pos + 3) & ~3
        (size,) = u32.unpack_from(body, pos)
        if size < 1:
            raise TfDecodeError("CDR string without terminator")
        return bytes(body[pos + 4 : pos + 3 + size]).decode(), pos + 4 + size

    (count,) = u32.unpack_from(body, 0)
    pos = 4
    out = []
    for _ in range(count):
        pos = (pos + 3) & ~3
        sec, nsec = i32u32.unpack_from(body, pos)
        parent, pos = string(pos + 8)
        child, pos = string(pos)
        pos = (pos + 7) & ~7
        values = seven.unpack_from(body, pos)
        pos += 56
        out.append(TransformRecord(parent, child, sec * 1_000_000_000 + nsec, values[:3], values[3:]))
    if len(body) - pos > 3:  # CDR may pad the end to a multiple of 4
        raise TfDecodeError(f"TFMessage of {len(data)} bytes has {len(body) - pos} trailing bytes")
    return out
