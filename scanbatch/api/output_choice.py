"""What OUTPUT will be (family, ROS 2 storage, compression), from its name and the options, refusing a
combination that would be ignored or misread instead of going along with it in silence."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from scanbatch.errors import ScanbatchError
from scanbatch.io import STDIO, STREAMING, TABLE, family_of, named_by, output_family, suffix_words

ALL_COMPRESSIONS = tuple(sorted({c for family in TABLE for c in family.compressions}))  # none, bz2, lz4, zstd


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
    row = family_of(family)
    suffix = Path(path).suffix.lower() if path != STDIO else ""
    named = named_by(suffix) if suffix else None
    if fmt and named and (named.name != fmt or suffix != named.output_suffix):
        wanted = family_of(fmt)
        hint = "rename it" if wanted.output_suffix else f"{wanted.title} is a folder: name it without an extension"
        raise ScanbatchError(
            f"--format {fmt}: OUTPUT {path} is named like {suffix_words(suffix)}; {hint}, or drop --format"
        )
    if path == STDIO and not row.streams:
        raise ScanbatchError(f"--format {family}: only {STREAMING.label} can be written to stdout (OUTPUT -)")
    if storage and not row.storages:
        stored = next(f for f in TABLE if f.storages)
        raise ScanbatchError(
            f"--storage {storage} is for {stored.kind} outputs; OUTPUT {path} is {row.title} ({stored.title} is a "
            f"folder: name OUTPUT without an extension, or give --format {stored.name})"
        )
    if compression and compression not in row.compressions:
        raise ScanbatchError(f"--compression {compression}: {row.title} takes {', '.join(row.compressions)}")
    return OutputChoice(family, storage, compression)
