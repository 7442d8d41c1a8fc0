"""What OUTPUT will be (family, ROS 2 storage, compression), from its name and the options, refusing a
combination that would be ignored or misread instead of going along with it in silence."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from scanbatch.errors import ScanbatchError
from scanbatch.io import MCAP, ROSBAG1, ROSBAG2, STDIO, output_family

# What each family can be compressed with: MCAP chunks as `mcap filter --compression`, ROS1 chunks as
# `rosbag record` (--bz2, --lz4), ROS 2 bags as rosbags-convert --compress (zstd; see README).
COMPRESSIONS = {MCAP: ("none", "lz4", "zstd"), ROSBAG1: ("none", "bz2", "lz4"), ROSBAG2: ("none", "zstd")}
ALL_COMPRESSIONS = ("none", "bz2", "lz4", "zstd")
_FAMILY_OF_SUFFIX = {".mcap": MCAP, ".bag": ROSBAG1, ".db3": ROSBAG2}
_NAMES = {MCAP: "an MCAP file", ROSBAG1: "a ROS1 bag", ROSBAG2: "a ROS 2 bag"}
_SUFFIX_NAMES = {".mcap": _NAMES[MCAP], ".bag": _NAMES[ROSBAG1], ".db3": "a ROS 2 bag's sqlite3 file"}


@dataclass(frozen=True)
class OutputChoice:
    family: str
    storage: str | None = None  # ROS 2 bags: mcap or sqlite3 (None: mcap)
    compression: str | None = None  # None: like the input (see the writers)


def choose_output(
    path: str, fmt: str | None, storage: str | None, compression: str | None, stream: bool = False
) -> OutputChoice:
    """The output's family by ``--format`` or OUTPUT's extension (MCAP for a ``stream``: a device or FIFO),
    checked against ``--storage`` and ``--compression``."""
    family = output_family(path, fmt, stream)
    suffix = Path(path).suffix.lower() if path != STDIO else ""
    named = _FAMILY_OF_SUFFIX.get(suffix)
    if fmt and named and (named != fmt or suffix == ".db3"):
        hint = "a ROS 2 bag is a folder: name it without an extension" if fmt == ROSBAG2 else "rename it"
        raise ScanbatchError(
            f"--format {fmt}: OUTPUT {path} is named like {_SUFFIX_NAMES[suffix]}; {hint}, or drop --format"
        )
    if path == STDIO and family != MCAP:
        raise ScanbatchError(f"--format {family}: only MCAP can be written to stdout (OUTPUT -)")
    if storage and family != ROSBAG2:
        raise ScanbatchError(
            f"--storage {storage} is for ROS 2 bag outputs; OUTPUT {path} is {_NAMES[family]} "
            "(a ROS 2 bag is a folder: name OUTPUT without an extension, or give --format rosbag2)"
        )
    if compression and compression not in COMPRESSIONS[family]:
        raise ScanbatchError(f"--compression {compression}: {_NAMES[family]} takes {', '.join(COMPRESSIONS[family])}")
    return OutputChoice(family, storage, compression)
