"""sensor_msgs/LaserScan <-> bytes for ROS1 and CDR (both byte orders), many scans at a time.

Every payload of one layout (byte order, frame_id length, beam and intensities counts) has the same
size and the same field offsets, so a numpy structured dtype describes it exactly: a whole group of
messages is decoded with one ``np.frombuffer`` and encoded with one ``tobytes``.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from scanbatch.errors import DamagedInputError
from scanbatch.scan import GEOMETRY_FIELDS, ScanBatch

ROS1 = "ros1"
CDR_LE = "cdr"
CDR_BE = "cdr-be"
_CDR_HEADER = {CDR_LE: b"\x00\x01\x00\x00", CDR_BE: b"\x00\x00\x00\x00"}


class CodecError(DamagedInputError):
    """A payload that is not a well-formed LaserScan."""


class Layout(NamedTuple):
    """What fixes a LaserScan payload's size and offsets."""

    variant: str  # ROS1, CDR_LE or CDR_BE
    frame_len: int  # bytes of frame_id, without the CDR terminator
    beams: int
    n_intensities: int


def layout_of(data: bytes, encoding: str) -> Layout:
    """Read a payload's layout from its length fields; raise CodecError if they disagree with its size."""
    try:
        if encoding == ROS1:
            variant, order, frame_len = ROS1, "<", struct.unpack_from("<I", data, 12)[0]
            base = 16 + frame_len
        elif encoding == "cdr":
            kind = data[:2]
            if kind not in (b"\x00\x01", b"\x00\x00"):
                raise CodecError(f"unsupported CDR encapsulation {data[:4].hex()} (want plain CDR)")
            variant = CDR_LE if kind == b"\x00\x01" else CDR_BE
            order = "<" if variant == CDR_LE else ">"
            size = struct.unpack_from(order + "I", data, 12)[0]
            if size < 1:
                raise CodecError("CDR string without terminator in header.frame_id")
            frame_len = size - 1
            base = 4 + ((12 + size + 3) & ~3)
        else:
            raise CodecError(f"cannot decode LaserScan in message encoding {encoding!r}")
        beams = struct.unpack_from(order + "I", data, base + 28)[0]
        n_intensities = struct.unpack_from(order + "I", data, base + 32 + 4 * beams)[0]
    except struct.error:
        raise CodecError(f"LaserScan payload truncated ({len(data)} bytes)") from None
    layout = Layout(variant, frame_len, beams, n_intensities)
    if len(data) != base + 4 * (len(GEOMETRY_FIELDS) + 2 + beams + n_intensities):  # message_dtype's itemsize
        raise CodecError(
            f"LaserScan payload of {len(data)} bytes does not match its fields "
            f"({beams} ranges, {n_intensities} intensities)"
        )
    return layout


@lru_cache(maxsize=256)
def message_dtype(layout: Layout) -> np.dtype:
    """The structured dtype of one payload of this layout."""
    order = ">" if layout.variant == CDR_BE else "<"
    u4, f4 = order + "u4", order + "f4"
    fields: list[tuple[str, object, int]] = []
    if layout.variant == ROS1:
        fields += [("seq", u4, 0), ("sec", u4, 4), ("nsec", u4, 8), ("frame_size", u4, 12)]
        frame_at = 16
        base = 16 + layout.frame_len
    else:
        fields += [("encap", (np.uint8, 4), 0), ("sec", order + "i4", 4), ("nsec", u4, 8)]
        fields += [("frame_size", u4, 12)]
        frame_at = 16
        base = 4 + ((12 + layout.frame_len + 1 + 3) & ~3)
    if layout.frame_len:
        fields.append(("frame", f"V{layout.frame_len}", frame_at))  # raw bytes: 'S' would drop trailing NULs
    fields.append(("geometry", (f4, len(GEOMETRY_FIELDS)), base))
    ranges_at = base + 4 * len(GEOMETRY_FIELDS)
    fields += [("beams", u4, ranges_at), ("ranges", (f4, (layout.beams,)), ranges_at + 4)]
    intensities_at = ranges_at + 4 + 4 * layout.beams
    fields += [("n_intensities", u4, intensities_at)]
    fields += [("intensities", (f4, (layout.n_intensities,)), intensities_at + 4)]
    names, formats, offsets = zip(*fields)
    itemsize = intensities_at + 4 + 4 * layout.n_intensities
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


def decode_scans(payloads: Sequence[bytes], layouts: Sequence[Layout]) -> ScanBatch:
    """Decode payloads that share beam and intensities counts (their ``layout_of``) into one batch."""
    n = len(payloads)
    batch = ScanBatch.empty(n, layouts[0].beams, layouts[0].n_intensities, fill=False)  # every row is written
    groups: dict[Layout, list[int]] = {}
    for i, layout in enumerate(layouts):
        groups.setdefault(layout, []).append(i)
    for layout, where in groups.items():
        whole = len(where) == n
        records = np.frombuffer(b"".join(payloads[i] for i in where), dtype=message_dtype(layout))
        rows = slice(None) if whole else np.asarray(where)
        batch.ranges[rows] = records["ranges"]
        batch.intensities[rows] = records["intensities"]
        geometry = records["geometry"]
        for k, name in enumerate(GEOMETRY_FIELDS):
            getattr(batch, name)[rows] = geometry[:, k]
        batch.stamp_sec[rows] = records["sec"]
        batch.stamp_nsec[rows] = records["nsec"]
        if layout.variant == ROS1:
            batch.seq[rows] = records["seq"]
        batch.frame_id[rows] = _frame_ids(records, layout)
    return batch


def _frame_ids(records: np.ndarray, layout: Layout) -> np.ndarray | str:
    """frame_id as text that holds its bytes exactly (most batches share one frame): bytes that are not UTF-8
    decode as surrogates, and ``frame_bytes`` gives them back (ROS1 strings are bytes; the original keeps them)."""
    if not layout.frame_len:
        return ""
    raw = records["frame"]
    if (raw == raw[0]).all():
        return frame_text(raw[0].tobytes())
    return np.array([frame_text(f.tobytes()) for f in raw], dtype=object)


def frame_text(raw: bytes) -> str:
    """A frame_id's bytes as text that ``frame_bytes`` turns back into the same bytes."""
    return raw.decode("utf-8", "surrogateescape")


def frame_bytes(frame: str) -> bytes:
    """The bytes of a frame_id as the recording holds them (see ``_frame_ids``)."""
    return frame.encode("utf-8", "surrogateescape")


def encode_groups(batch: ScanBatch, variant: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Encode a batch as (rows, payloads) groups, one per frame_id length: ``payloads`` is a
    ``(len(rows), size)`` uint8 array holding one serialised LaserScan per row."""
    frame_ids = batch.frame_id
    if len(batch) and (frame_ids == frame_ids[0]).all():  # the usual case: one frame for the whole batch
        groups = {frame_bytes(frame_ids[0]): np.arange(len(batch))}
    else:
        by_frame: dict[bytes, list[int]] = {}
        for i, frame in enumerate(frame_ids):
            by_frame.setdefault(frame_bytes(frame), []).append(i)
        groups = {frame: np.asarray(rows) for frame, rows in by_frame.items()}
    return [(rows, _encode_group(batch, rows, frame, variant)) for frame, rows in groups.items()]


def _encode_group(batch: ScanBatch, rows: np.ndarray, frame: bytes, variant: str) -> np.ndarray:
    layout = Layout(variant, len(frame), batch.beams, batch.intensities.shape[1])
    dtype = message_dtype(layout)
    take = slice(None) if len(rows) == len(batch) else rows
    records = np.empty(len(rows), dtype)  # every field is written below, and the padding zeroed
    fields: Mapping[str, tuple[Any, ...]] = dtype.fields or {}  # message_dtype's: a structured dtype
    pad_from, pad_to = 16 + len(frame), fields["geometry"][1]  # CDR: frame_id's NUL, then alignment
    if pad_to > pad_from:
        records.view(np.uint8).reshape(len(rows), dtype.itemsize)[:, pad_from:pad_to] = 0
    if variant == ROS1:
        records["seq"] = batch.seq[take]
        records["frame_size"] = len(frame)
    else:
        records["encap"] = np.frombuffer(_CDR_HEADER[variant], np.uint8)
        records["frame_size"] = len(frame) + 1
    records["sec"] = batch.stamp_sec[take]
    records["nsec"] = batch.stamp_nsec[take]
    if frame:
        records["frame"] = frame
    records["geometry"] = np.stack([getattr(batch, name)[take] for name in GEOMETRY_FIELDS], axis=1)
    records["beams"] = layout.beams
    records["ranges"] = batch.ranges[take]
    records["n_intensities"] = layout.n_intensities
    records["intensities"] = batch.intensities[take]
    return records.view(np.uint8).reshape(len(rows), dtype.itemsize)


def encode_scans(batch: ScanBatch, variant: str) -> list[bytes]:
    """Encode every scan of a batch into payloads of the given variant (ROS1, CDR_LE or CDR_BE)."""
    out: list[bytes] = [b""] * len(batch)
    for rows, payloads in encode_groups(batch, variant):
        for i, payload in zip(rows.tolist(), payloads, strict=True):
            out[i] = payload.tobytes()
    return out
