"""Bounded decompression: a few hostile kilobytes never expand into gigabytes of memory or disk.

Everything compressed that scanbatch reads (MCAP and ROS1 bag chunks, ROS 2 messages and files) is
decompressed with a ceiling on its output, its allowance: the size it states where the format states
one, never more than ``--max-chunk-size`` (a chunk is held in memory whole) nor more than data of its
compressed size could plausibly hold (64 times as much, or 1 GiB, whichever is larger: real chunks
compress 2 to 10 times; a compression bomb expands thousands of times). Data that would exceed its
allowance is reported as damaged and skipped, like a chunk that does not decompress.
"""

from __future__ import annotations

import bz2
import re
from collections.abc import Callable, Iterator
from typing import BinaryIO, Protocol

import lz4.frame  # type: ignore[import-untyped]
import zstandard

from scanbatch.errors import DamagedInputError, ScanbatchError

DEFAULT_MAX_CHUNK = 32 << 20
PLAUSIBLE_RATIO = 64
PLAUSIBLE_FLOOR = 1 << 30
_PIECE = 1 << 20
_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30}


class TooLarge(DamagedInputError):
    """Compressed data whose output would exceed its allowance (a compression bomb, or a damaged size)."""


def plausible(compressed_size: int) -> int:
    """The most data of this compressed size can plausibly hold."""
    return max(PLAUSIBLE_RATIO * compressed_size, PLAUSIBLE_FLOOR)


def check_size(what: str, size: int, compressed_size: int, max_chunk: int) -> None:
    """Refuse a stated (or found) uncompressed size beyond the allowance, saying which bound it broke."""
    if size > plausible(compressed_size):
        raise TooLarge(
            f"{what} states {size} bytes uncompressed from {compressed_size} compressed, more than it can "
            "plausibly hold (damaged, or a compression bomb)"
        )
    if size > max_chunk:
        raise TooLarge(
            f"{what} holds {size} bytes uncompressed, more than --max-chunk-size {format_size(max_chunk)} "
            "(raise --max-chunk-size to read it)"
        )


def inflate(what: str, compression: str, data: bytes, max_chunk: int, stated: int | None = None) -> bytes:
    """The whole decompressed ``data``; raise DamagedInputError if it does not decompress, exceeds its
    allowance or (with ``stated``) is not exactly the size it states."""
    if stated is not None:
        check_size(what, stated, len(data), max_chunk)
    limit = min(plausible(len(data)), max_chunk) if stated is None else stated
    if compression in ("", "none"):
        out = data
    else:
        try:
            out = _DECOMPRESS[compression](data, limit)
        except KeyError:
            raise DamagedInputError(f"{what} uses an unknown compression {compression!r}") from None
        except TooLarge:
            if stated is not None:
                raise TooLarge(f"{what} decompresses to more than the {stated} bytes it states") from None
            if limit < max_chunk:
                raise TooLarge(
                    f"{what} decompresses to more than {len(data)} compressed bytes can plausibly hold "
                    "(damaged, or a compression bomb)"
                ) from None
            raise TooLarge(
                f"{what} decompresses to more than --max-chunk-size {format_size(max_chunk)} "
                "(raise --max-chunk-size to read it)"
            ) from None
        except (zstandard.ZstdError, OSError, ValueError, RuntimeError, EOFError, MemoryError) as err:
            reason = "it is cut short" if isinstance(err, EOFError) else f"its {compression} data is damaged"
            raise DamagedInputError(f"{what} does not decompress ({reason})") from None
    if stated is not None and len(out) != stated:
        raise DamagedInputError(f"{what} holds {len(out)} bytes uncompressed, not the {stated} it states")
    return out


def inflate_prefix(compression: str, data: bytes | memoryview, limit: int) -> bytes:
    """As much as decompresses of ``data`` that may be cut off anywhere, at most ``limit`` bytes; never an error
    (a chunk the file cuts off: its whole records can still be recovered)."""
    data = bytes(data)  # a view of the cut chunk's record
    try:
        if compression in ("", "none"):
            return data[:limit]
        if compression == "zstd":
            return zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True).read(limit)
        return _STREAMS[compression]().decompress(data, limit)
    except Exception:  # damaged from the start, or an unknown compression
        return b""


def inflate_file(source: BinaryIO, target: BinaryIO, compressed_size: int, what: str) -> None:
    """Decompress a zstd file into ``target`` in pieces (a ROS 2 bag's per-file compression), refusing more
    than a file of ``compressed_size`` can plausibly hold."""
    limit = plausible(compressed_size)
    written = 0
    try:
        reader = zstandard.ZstdDecompressor().stream_reader(source, read_across_frames=True)
        while piece := reader.read(_PIECE):
            written += len(piece)
            if written > limit:
                raise TooLarge(
                    f"{what} decompresses to more than {limit} bytes, more than {compressed_size} compressed bytes "
                    "can plausibly hold (damaged, or a compression bomb)"
                )
            target.write(piece)
    except zstandard.ZstdError:
        raise DamagedInputError(f"{what} does not decompress (its zstd data is damaged)") from None


def _zstd(data: bytes, limit: int) -> bytes:
    """A frame decompressed into a buffer of at most ``limit`` bytes (as the mcap library does, with a ceiling);
    concatenated frames, rare, are read in pieces."""
    try:
        size = zstandard.frame_content_size(data)
    except zstandard.ZstdError:
        size = -1
    if size > limit:
        raise TooLarge("too large")
    try:
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=limit, allow_extra_data=False)
    except zstandard.ZstdError as err:
        several = "unused data" in str(err)
        if size >= 0 and not several:
            raise  # a frame of known size that is damaged
        out = _zstd_frames(data, limit)  # TooLarge past the limit (a frame without size that is a bomb)
        if several:
            return out
        raise  # cut off or damaged


def _zstd_frames(data: bytes, limit: int) -> bytes:
    reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
    pieces, total = [], 0
    while piece := reader.read(_PIECE):
        total += len(piece)
        if total > limit:
            raise TooLarge("too large")
        pieces.append(piece)
    return b"".join(pieces)


class _Decompressor(Protocol):
    """What bz2's and lz4's stream decompressors have in common."""

    @property
    def eof(self) -> bool: ...

    @property
    def needs_input(self) -> bool: ...

    @property
    def unused_data(self) -> bytes: ...

    def decompress(self, data: bytes, max_length: int = -1, /) -> bytes: ...


def _stream(new: Callable[[], _Decompressor]) -> Callable[[bytes, int], bytes]:
    def decompress(data: bytes, limit: int) -> bytes:
        return b"".join(_pieces(new, data, limit))

    return decompress


def _pieces(new: Callable[[], _Decompressor], data: bytes, limit: int, complete: bool = True) -> Iterator[bytes]:
    """Decompressed pieces of concatenated streams (bz2, lz4 frames). ``complete``: TooLarge past ``limit``,
    EOFError when the data ends inside a stream; else the pieces stop quietly at either. Each call asks for
    the whole allowance left, so an honest stream comes out in one piece."""
    total = 0
    while data:
        decompressor = new()
        piece = decompressor.decompress(data, limit + complete - total)
        while True:
            total += len(piece)
            if total > limit:
                raise TooLarge("too large")
            yield piece
            if decompressor.eof:
                break
            if decompressor.needs_input or total == limit:
                if complete and decompressor.needs_input:
                    raise EOFError("the compressed data ends before its stream does")
                return
            piece = decompressor.decompress(b"", limit + complete - total)
        data = decompressor.unused_data


_STREAMS: dict[str, Callable[[], _Decompressor]] = {"bz2": bz2.BZ2Decompressor, "lz4": lz4.frame.LZ4FrameDecompressor}
_DECOMPRESS: dict[str, Callable[[bytes, int], bytes]] = {
    "zstd": _zstd,
    "bz2": _stream(bz2.BZ2Decompressor),
    "lz4": _stream(lz4.frame.LZ4FrameDecompressor),
}


def parse_size(text: str) -> int:
    """``64M``, ``1G``, ``512K`` or a number of bytes (binary units, as ``--max-chunk-size`` takes them)."""
    match = re.fullmatch(r"\s*(\d+)\s*([KMG]?)(?:i?B)?\s*", text, re.IGNORECASE)
    if not match or int(match.group(1)) == 0:
        raise ScanbatchError(f"--max-chunk-size: {text!r} is not a size; give one such as 64M, 1G or a number of bytes")
    return int(match.group(1)) * _UNITS[match.group(2).upper()]


def format_size(size: int) -> str:
    for unit in ("G", "M", "K"):
        if size % _UNITS[unit] == 0:
            return f"{size // _UNITS[unit]}{unit}"
    return str(size)


def stored_limit(max_chunk: int) -> int:
    """The largest chunk record worth reading for a ``max_chunk`` content: zstd and lz4 grow incompressible
    data by well under 1/128."""
    return max_chunk + max_chunk // 128 + 4096
