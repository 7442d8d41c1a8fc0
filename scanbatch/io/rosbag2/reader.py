"""Opening a ROS 2 bag for reading: its metadata.yaml (or, when that is missing or wrong, its storage files on
their own, with a word), per-file compression undone into a temporary folder, then the storage's reader: mcap
storage as MCAP (scanbatch's MCAP reader), sqlite3 storage with scanbatch's sqlite3 storage reader.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from scanbatch.errors import DamagedInputError, UnreadableInputError
from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, inflate_file
from scanbatch.io.records import ROSBAG2, DamageLog, Reader, SourceInfo
from scanbatch.io.rosbag2.folders import STORAGE_SUFFIXES, storage_files
from scanbatch.io.rosbag2.metadata import COMPRESSED_SUFFIX, BagMetadata, MetadataError, custom_data, read_metadata


def open_rosbag2(path: Path, strict: bool = False, max_chunk: int = DEFAULT_MAX_CHUNK) -> Reader:
    """A ROS 2 bag directory, or a lone .db3 (read on its own); ``max_chunk``: --max-chunk-size (also the most a
    compressed message may decompress to)."""
    damage = DamageLog(str(path), strict)
    meta = _metadata(path, damage) if path.is_dir() else None
    if meta is not None:
        files, storage, mode = meta.files, meta.storage, meta.compression_mode
    else:  # storage files on their own (at least one: see _metadata), or a lone sqlite3 file
        files = storage_files(path) if path.is_dir() else [path]
        storage, mode = STORAGE_SUFFIXES[files[0].suffix] if path.is_dir() else "sqlite3", ""
    info = SourceInfo(
        family=ROSBAG2,
        path=str(path),
        profile="ros2",
        storage=storage,
        compression="zstd" if mode else "",
        compression_mode=mode,
        custom_data=custom_data(meta.custom_data, damage) if meta is not None else {},
        message_count=meta.message_count if meta is not None else None,
    )
    with contextlib.ExitStack() as stack:
        unpacked = None
        if mode == "file":
            unpacked = tempfile.TemporaryDirectory(prefix="scanbatch-")
            stack.callback(unpacked.cleanup)
            files = _unpack(path, files, Path(unpacked.name))
        if info.storage == "mcap":
            from scanbatch.io.rosbag2.mcap_storage import McapBagReader

            reader: Reader = McapBagReader(files, damage, info, max_chunk, unpacked)
        else:
            from scanbatch.io.rosbag2.sqlite_reader import SqliteBagReader

            listed = meta.topics if meta is not None else None
            reader = SqliteBagReader(files, damage, info, listed, max_chunk, unpacked)
        stack.pop_all()  # the reader removes the unpacked files when it is closed
    return reader


def _metadata(directory: Path, damage: DamageLog) -> BagMetadata | None:
    """The bag's metadata.yaml, or None (with a word) when its storage files are to be read on their own."""
    try:
        return read_metadata(directory)
    except MetadataError as err:
        files = storage_files(directory)
        if not files:
            raise UnreadableInputError(
                f"{directory}: {err}; and no .db3 or .mcap storage file is there to read"
            ) from None
        damage.note(
            str(err),
            f"read {', '.join(f.name for f in files)} on their own (`ros2 bag reindex {directory}` rebuilds "
            "metadata.yaml)",
            lost=False,
        )
        return None


def _unpack(directory: Path, files: list[Path], folder: Path) -> list[Path]:
    """Per-file compression: each storage file decompressed into ``folder`` (at most what its size can plausibly
    hold); a file that does not decompress is damage, not a metadata problem."""
    plain = []
    try:
        for source in files:
            target = folder / source.name.removesuffix(COMPRESSED_SUFFIX)  # bag_0.db3.zstd -> bag_0.db3
            with source.open("rb") as packed, target.open("wb") as out:
                inflate_file(packed, out, os.fstat(packed.fileno()).st_size, f"{source}: a zstd file")
            plain.append(target)
    except OSError as err:
        raise DamagedInputError(f"{directory}: cannot decompress its storage files ({err})") from None
    return plain
