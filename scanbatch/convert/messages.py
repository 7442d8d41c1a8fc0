"""Message bytes from one encoding to the other, decided once per connection and then applied per message.

Every type goes through rosbags' serde (``Typestore.ros1_to_cdr`` / ``cdr_to_ros1``, on the wire store of
scanbatch.convert.types). A LaserScan of the standard definition, the bulk of a recording scanbatch is given,
is moved by scanbatch's own splice instead: its fields after the header are 4-byte items, the same bytes in
ROS1 and little-endian CDR, so only the header is rewritten (ten times faster than rosbags' generated code,
and byte-identical to it: tests/convert/test_messages.py). As rosbags does, ``header.seq`` is dropped on the
way to ROS 2 and written as 0 on the way back.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from scanbatch.codec import CDR_LE, CodecError, layout_of

Convert = Callable[[bytes], bytes]
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
_PAD = (b"\0" * 4, b"\0" * 3, b"\0" * 2, b"\0")  # frame_id's NUL and the alignment after it, by len(frame_id) % 4


class MessageConversionError(ValueError):
    """A message that does not decode as its connection's definition (it cannot be converted)."""


def scan_ros1_to_cdr(data: bytes) -> bytes:
    """A standard ROS1 LaserScan as little-endian CDR."""
    try:
        n = layout_of(data, "ros1").frame_len
    except CodecError as err:
        raise MessageConversionError(str(err)) from None
    return b"".join(
        (_CDR_LE_HEADER, data[4:12], (n + 1).to_bytes(4, "little"), data[16 : 16 + n], _PAD[n % 4], data[16 + n :])
    )


def scan_cdr_to_ros1(data: bytes, slow: Convert) -> bytes:
    """A standard CDR LaserScan as ROS1 (``slow``: the converter for big-endian CDR)."""
    try:
        layout = layout_of(data, "cdr")
    except CodecError as err:
        raise MessageConversionError(str(err)) from None
    if layout.variant != CDR_LE:
        return slow(data)
    n = layout.frame_len
    tail = 4 + ((12 + n + 1 + 3) & ~3)
    return b"".join((b"\0\0\0\0", data[4:12], n.to_bytes(4, "little"), data[16 : 16 + n], data[tail:]))


def rosbags_converter(store: Any, name: str, to_cdr: bool) -> Convert:
    """rosbags' converter of type ``name`` on its wire store (big-endian CDR is made little-endian first)."""
    if to_cdr:

        def ros1_to_cdr(data: bytes) -> bytes:
            try:
                return bytes(store.ros1_to_cdr(data, name))
            except Exception as err:  # rosbags' SerdeError, struct.error, IndexError on a short payload
                raise MessageConversionError(_why(err)) from None

        return ros1_to_cdr

    def cdr_to_ros1(data: bytes) -> bytes:
        try:
            if data[:2] == b"\x00\x00":  # big-endian CDR: rosbags converts little-endian only
                data = bytes(store.serialize_cdr(store.deserialize_cdr(data, name), name, little_endian=True))
            return bytes(store.cdr_to_ros1(data, name))
        except Exception as err:
            raise MessageConversionError(_why(err)) from None

    return cdr_to_ros1


def converter(store: Any, name: str, to_cdr: bool, standard_scan: bool) -> Convert:
    """The converter of one connection's messages."""
    general = rosbags_converter(store, name, to_cdr)
    if not standard_scan:
        return general
    if to_cdr:
        return scan_ros1_to_cdr
    return lambda data: scan_cdr_to_ros1(data, general)


def _why(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__
