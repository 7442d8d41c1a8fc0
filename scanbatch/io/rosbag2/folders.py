"""Which folder is one ROS 2 bag: one with a metadata.yaml, or whose storage files are one bag's numbered splits.

Anything else holding recordings (ten .mcap files of ten runs, .bag files beside .db3 files) is a folder of
separate recordings, which scanbatch does not merge into one.
"""

from __future__ import annotations

import re
from pathlib import Path

from scanbatch.errors import UnreadableInputError

STORAGE_SUFFIXES = {".db3": "sqlite3", ".mcap": "mcap"}
_RECORDING_SUFFIXES = (*STORAGE_SUFFIXES, ".bag")
_SPLIT = re.compile(r"(?P<stem>.*)_(?P<number>\d+)")


def storage_files(directory: Path) -> list[Path]:
    """The .db3/.mcap files of a bag directory, splits in their number's order (name_2 before name_10)."""
    files = [p for p in directory.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file()]
    return sorted(files, key=_split_key)


def _split_key(path: Path) -> tuple:
    match = _SPLIT.fullmatch(path.stem)
    return (match["stem"], int(match["number"]), path.name) if match else (path.stem, -1, path.name)


def check_one_bag(directory: Path) -> list[Path]:
    """The storage files of a folder without metadata.yaml that holds one bag (one file, or the numbered splits
    of one name); raise UnreadableInputError for a folder of several recordings or of none."""
    found = sorted(p for p in directory.iterdir() if p.suffix in _RECORDING_SUFFIXES and p.is_file())
    files = storage_files(directory)
    if not found:
        raise UnreadableInputError(
            f"{directory}: a directory without metadata.yaml or .db3/.mcap files is not a ROS 2 bag"
        )
    stems = {match["stem"] if (match := _SPLIT.fullmatch(p.stem)) else None for p in files}
    one_kind = len(found) == len(files) and len({p.suffix for p in files}) == 1  # no .bag, no mix of storages
    if one_kind and (len(files) == 1 or (len(stems) == 1 and None not in stems)):
        return files
    if len(found) == 1:
        raise UnreadableInputError(
            f"{directory}: holds {found[0].name}, which is not a ROS 2 bag; give the file itself"
        )
    raise UnreadableInputError(
        f"{directory}: a folder of {len(found)} separate recordings ({_listing(found)}), not one ROS 2 bag "
        "(which has a metadata.yaml, or storage files name_0, name_1, ... of one name); give them one at a time"
    )


def _listing(found: list[Path]) -> str:
    """'3 .mcap: a.mcap, b.mcap, c.mcap; 10 .bag: a.bag, b.bag, ...'"""
    parts = []
    for suffix in _RECORDING_SUFFIXES:
        names = [p.name for p in found if p.suffix == suffix]
        if names:
            shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
            parts.append(f"{len(names)} {suffix}: {shown}")
    return "; ".join(parts)
