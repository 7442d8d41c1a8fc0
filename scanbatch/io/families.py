"""The recording families scanbatch reads and writes, in one table: how each is told from its bytes, the names
an OUTPUT of it has, the compressions and storages it can be written with, and how its readers and writers
are opened. Adding a family is a subpackage of scanbatch.io (detect, open_reader, open_writer), one row
here and its tests; nothing else dispatches on the family.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from scanbatch.io import mcap, rosbag1, rosbag2
from scanbatch.io.records import MCAP, ROSBAG1, ROSBAG2, Reader, SourceInfo, Writer

Detect = Callable[[Path, "bytes | None"], "Path | None"]  # (path, its first bytes; None for a folder) -> to open
OpenReader = Callable[[str, Path, bool, int, bool], Reader]  # (INPUT, path to open, strict, max_chunk, read once)
OpenWriter = Callable[[Path | None, SourceInfo, "str | None", "BinaryIO | None", "str | None"], Writer]


@dataclass(frozen=True)
class Family:
    """One row of the table."""

    name: str  # as --format names it
    label: str  # in words: 'MCAP'
    kind: str  # in words, without an article: 'MCAP file'
    title: str  # with one: 'an MCAP file'
    output_suffix: str  # what an OUTPUT of this family is named ('' : a folder, no extension)
    compressions: tuple[str, ...]  # what --compression can choose
    detect: Detect  # the path to open when these bytes (or this folder) are this family's; None: not its
    open_reader: OpenReader
    open_writer: OpenWriter
    storages: tuple[str, ...] = ()  # what --storage can choose (the first is the default)
    streams: bool = False  # read from and written to stdin, stdout, a FIFO or a device
    part_of: Callable[[Path, bytes], Path | None] | None = None  # a file that is part of a recording: that one
    also_named: Mapping[str, str] = field(default_factory=dict)  # other suffixes naming it: suffix -> words


TABLE: tuple[Family, ...] = (
    Family(
        name=MCAP,
        label="MCAP",
        kind="MCAP file",
        title="an MCAP file",
        output_suffix=".mcap",
        compressions=("none", "lz4", "zstd"),  # as `mcap filter --compression`
        detect=mcap.detect,
        open_reader=mcap.open_reader,
        open_writer=mcap.open_writer,
        streams=True,
    ),
    Family(
        name=ROSBAG1,
        label="ROS1",
        kind="ROS1 bag",
        title="a ROS1 bag",
        output_suffix=".bag",
        compressions=("none", "bz2", "lz4"),  # as `rosbag record --bz2/--lz4`
        detect=rosbag1.detect,
        open_reader=rosbag1.open_reader,
        open_writer=rosbag1.open_writer,
    ),
    Family(
        name=ROSBAG2,
        label="ROS 2",
        kind="ROS 2 bag",
        title="a ROS 2 bag",
        output_suffix="",  # a folder
        compressions=("none", "zstd"),  # as `rosbags-convert --compress`
        detect=rosbag2.detect,
        open_reader=rosbag2.open_reader,
        open_writer=rosbag2.open_writer,
        storages=rosbag2.STORAGES,  # mcap, sqlite3
        part_of=rosbag2.part_of,  # a .db3 or .mcap beside a metadata.yaml: the whole bag
        also_named={".db3": "a ROS 2 bag's sqlite3 file"},
    ),
)
BY_NAME = {family.name: family for family in TABLE}
STREAMING = next(family for family in TABLE if family.streams)  # what stdin, stdout, FIFOs and devices carry


def family(name: str) -> Family:
    return BY_NAME[name]


def named_by(suffix: str) -> Family | None:
    """The family an output name's suffix means ('' : a folder), also the suffixes that are no output name."""
    return next((f for f in TABLE if suffix == f.output_suffix or suffix in f.also_named), None)


def suffix_words(suffix: str) -> str:
    """What a name with this suffix is, in words ('an MCAP file', "a ROS 2 bag's sqlite3 file")."""
    found = named_by(suffix)
    assert found is not None
    return found.also_named.get(suffix, found.title)


def one_of() -> str:
    """'an MCAP file, ROS1 bag or ROS 2 bag'."""
    rest = [f.kind for f in TABLE[1:]]
    return f"{TABLE[0].title}, {', '.join(rest[:-1])} or {rest[-1]}" if len(rest) > 1 else f"{TABLE[0].title}"
