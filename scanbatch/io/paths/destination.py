"""Where an output may go: rules checked before anything is read or written, so that no input is ever removed or
changed, however the paths are spelled (symlinks, ``..``, hard links, bind mounts).

An output (OUTPUT, or the ``--report`` FILE) is refused, in one line with exit code 2, when it

- names no new entry (``.``, ``..``, ``/``) or a name scanbatch keeps for its temporaries;
- is in a folder that does not exist;
- is, holds, or lies inside an input (the recording, a chain file, a file redirected to standard input),
  compared both by resolved path and by device and inode;
- is a symbolic link, unless the link leads to a character device or FIFO: scanbatch neither writes
  through a link nor replaces one;
- exists, without ``--force``; and even with it, unless it is a regular file or a folder that holds
  one ROS 2 bag and nothing else;
- is a block device or a socket.

A character device or FIFO (``/dev/null``, a named pipe, ``/dev/stdout`` on a pipe) is written as a stream, as
``-`` is: never created, never replaced. Everything else is written beside the output and renamed into
place (scanbatch.io.paths.atomic), and only if what is there is still what these checks saw.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import stat
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, BinaryIO

from scanbatch.errors import ScanbatchError
from scanbatch.io.paths.rename import Identity, identity

TEMPORARY_NAME = re.compile(r"\.(?P<name>.+)\.scanbatch-(?P<pid>\d+)")
_STREAMS = (stat.S_IFCHR, stat.S_IFIFO)
_BAG_FILE = re.compile(r"(?P<stem>.+)\.(db3|mcap)(\.zstd)?(?P<sidecar>-wal|-shm|-journal)?")
_SPLIT = re.compile(r"(?P<prefix>.*)_\d+")

FileId = tuple[int, int]  # device, inode


@dataclass(frozen=True)
class Guard:
    """Something the run reads (or writes elsewhere), which no output may be, hold, or lie inside."""

    label: str  # for messages: 'the INPUT in.mcap', 'the chain file chain.yaml'
    real: Path | None  # the resolved path; None for standard input, known only by its device and inode
    own: FileId | None
    members: frozenset[FileId] = frozenset()  # the files in it, when it is a folder (a ROS 2 bag is flat)
    folder: bool = False


def guard(path: str | Path, label: str) -> Guard:
    real = Path(os.path.realpath(path))
    try:
        found = os.stat(real)
    except OSError:
        return Guard(label, real, None)
    folder = stat.S_ISDIR(found.st_mode)
    members = _entry_ids(real) if folder else set()
    return Guard(label, real, _file_id(found), frozenset(members), folder)


def input_guards(input_path: str, recording: Path, chain_files: Iterable[str], stdin: bool) -> list[Guard]:
    """The inputs of a run: the recording as given and the whole bag a storage file in it stands for, the
    chain files, and (``stdin``: INPUT is ``-``) the file standard input is redirected from."""
    guards = []
    if stdin:
        found = _stat_of(sys.stdin)
        if found is not None and stat.S_ISREG(found.st_mode):
            guards.append(Guard("the INPUT (the file on standard input)", None, _file_id(found)))
    else:
        if os.path.realpath(recording) != os.path.realpath(input_path):
            guards.append(guard(recording, f"the INPUT bag {recording}"))
        guards.append(guard(input_path, f"the INPUT {input_path}"))
    guards.extend(guard(path, f"the chain file {path}") for path in chain_files)
    return guards


def stdout_guard() -> Guard:
    """Standard output, when OUTPUT goes there: no other output may be written into it."""
    found = _stat_of(sys.stdout)
    return Guard("standard output, where OUTPUT goes", None, None if found is None else _file_id(found))


def check_stdout(guards: Iterable[Guard]) -> None:
    """Refuse OUTPUT ``-`` when standard output is redirected into an input (``>> in.mcap``)."""
    found = _stat_of(sys.stdout)
    if found is None or not stat.S_ISREG(found.st_mode):
        return
    for g in guards:
        if _file_id(found) == g.own or _file_id(found) in g.members:
            raise ScanbatchError(f"standard output is {g.label}; write the result to a new path")


@dataclass
class Destination:
    """An output path that passed the checks, and what was found there."""

    path: str  # as given
    what: str  # 'OUTPUT' or '--report'
    place: Path  # the entry to write: the resolved folder joined with the name
    stream: bool = False  # a character device or FIFO: written as it is, never replaced
    found: Identity | None = None  # the entry at ``place`` at the start (a stream: what the path leads to)
    complete: bool = False  # set once the output is whole and in place

    @property
    def label(self) -> str:
        return self.path if self.what == "OUTPUT" else f"{self.what} {self.path}"

    def guard(self) -> Guard:
        """This output as a guard, for the outputs checked after it."""
        own = (self.found.dev, self.found.ino) if self.found else None
        return Guard(f"OUTPUT {self.path}", self.place, own, folder=True)

    def writes_stdout(self) -> bool:
        """Whether this is a stream into what standard output is (/dev/stdout on a pipe)."""
        stdout = _stat_of(sys.stdout)
        return (
            self.stream
            and self.found is not None
            and stdout is not None
            and self.found.same_object(Identity.of(stdout))
        )

    def open_stream(self) -> BinaryIO:
        """Open a stream destination for writing: never created, never truncated, and only if it is still the
        device or FIFO that was checked (and not a terminal)."""
        fd = os.open(self.path, os.O_WRONLY | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0))
        try:
            now = Identity.of(os.fstat(fd))
            if now.kind not in _STREAMS or self.found is None or not self.found.same_object(now):
                raise ScanbatchError(f"{self.label} changed since the run began; nothing was written")
            if os.isatty(fd):
                raise ScanbatchError(f"{self.label} is a terminal; write the recording to a file or a pipe")
        except BaseException:
            os.close(fd)
            raise
        return os.fdopen(fd, "wb")


def check_output(path: str, guards: Iterable[Guard], force: bool, what: str = "OUTPUT") -> Destination:
    """Check that ``path`` may be written (see the module's rules); return what to write and what was found."""
    label = path if what == "OUTPUT" else f"{what} {path}"
    subject = f"{path}: OUTPUT" if what == "OUTPUT" else label  # what the guards' words begin with
    given = Path(path)
    if given.name in ("", ".", ".."):
        example = os.path.join(path, "out.mcap" if what == "OUTPUT" else "report.html")
        raise ScanbatchError(f"{subject} names a folder itself, not a new file or folder in it (e.g. {example})")
    if TEMPORARY_NAME.fullmatch(given.name):
        raise ScanbatchError(f"{label}: names like .NAME.scanbatch-PID are scanbatch's temporaries; choose another")
    folder = Path(os.path.realpath(given.parent))
    if not folder.is_dir():
        raise ScanbatchError(f"{given.parent}: {'output' if what == 'OUTPUT' else 'report'} directory does not exist")
    place = folder / given.name
    found = identity(place)
    target = _followed(place) if found is not None and found.kind == stat.S_IFLNK else found
    held = _entry_ids(place) if found is not None and found.kind == stat.S_IFDIR else set()
    for g in guards:
        _check_guard(g, place, found, target, held, subject)
    kind = target.kind if target is not None else None
    if kind in _STREAMS:
        return Destination(path, what, place, stream=True, found=target)
    if found is not None and found.kind == stat.S_IFLNK:
        raise ScanbatchError(
            f"{label} is a symbolic link (to {os.readlink(place)}); scanbatch neither writes through a link "
            "nor replaces one: name its target, or remove the link"
        )
    if kind in (stat.S_IFBLK, stat.S_IFSOCK):
        noun = "block device" if kind == stat.S_IFBLK else "socket"
        raise ScanbatchError(f"{label} is a {noun}; scanbatch writes files, folders, pipes and character devices")
    if found is not None:
        if not force:
            raise ScanbatchError(f"{label} exists; use --force to replace it")
        if found.kind == stat.S_IFDIR and (why := _not_one_bag(place)):
            raise ScanbatchError(f"{label} is a folder that is not a ROS 2 bag ({why}); scanbatch will not replace it")
    return Destination(path, what, place, found=found)


def _check_guard(
    g: Guard, place: Path, found: Identity | None, target: Identity | None, held: set[FileId], subject: str
) -> None:
    """``found``: the entry at ``place``; ``target``: what it leads to; ``held``: the entries in it (a folder)."""
    ids = {(entry.dev, entry.ino) for entry in (found, target) if entry is not None}
    if g.real == place or g.own in ids:
        raise ScanbatchError(f"{subject} is {g.label}; write the result to a new path")
    if ids & g.members:
        raise ScanbatchError(f"{subject} is a file of {g.label} (a hard link); write the result to a new path")
    if g.folder and g.real is not None and (g.real in place.parents or g.own in _ancestor_ids(place)):
        raise ScanbatchError(f"{subject} lies inside {g.label}")
    folder = found is not None and found.kind == stat.S_IFDIR
    if (
        found is not None
        and folder
        and g.real is not None
        and (place in g.real.parents or (found.dev, found.ino) in _ancestor_ids(g.real))
    ):
        raise ScanbatchError(f"{subject} holds {g.label}; scanbatch will not replace it")
    if held & ({g.own} | g.members):
        raise ScanbatchError(f"{subject} holds a hard link of {g.label}; scanbatch will not replace it")


def _entry_ids(folder: Path) -> set[FileId]:
    """Device and inode of the entries in ``folder`` (a folder deeper inside is never replaced: see _not_one_bag)."""
    ids = set()
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            with contextlib.suppress(OSError):
                ids.add(_file_id(entry.stat(follow_symlinks=False)))
    return ids


def _ancestor_ids(path: Path) -> set[FileId]:
    """Device and inode of every folder above ``path`` (a bind mount has those of the folder it shows)."""
    ids = set()
    for parent in path.parents:
        with contextlib.suppress(OSError):
            ids.add(_file_id(os.stat(parent)))
    return ids


def _followed(path: Path) -> Identity | None:
    try:
        return Identity.of(os.stat(path))
    except OSError:  # a dangling link, a loop
        return None


def _stat_of(stream: IO) -> os.stat_result | None:
    """What a standard stream is (None when it is no file: replaced by a test runner, or closed)."""
    try:
        return os.fstat(stream.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return None


def _file_id(result: os.stat_result) -> FileId:
    return result.st_dev, result.st_ino


def _not_one_bag(folder: Path) -> str | None:
    """Why ``folder`` is not a folder holding one ROS 2 bag and nothing else (None: it is one, or empty)."""
    try:
        with os.scandir(folder) as scan:
            entries = list(scan)
    except OSError as err:
        return f"it cannot be listed: {err.strerror}"
    others = sorted(
        e.name
        for e in entries
        if not e.is_file(follow_symlinks=False) or (e.name != "metadata.yaml" and not _BAG_FILE.fullmatch(e.name))
    )
    if others:
        return f"it holds {', '.join(others[:3])}{', ...' if len(others) > 3 else ''}"
    if any(e.name == "metadata.yaml" for e in entries):
        return None
    stems = {m["stem"] for e in entries if (m := _BAG_FILE.fullmatch(e.name)) and not m["sidecar"]}
    splits = [m["prefix"] if (m := _SPLIT.fullmatch(stem)) else None for stem in stems]
    if len(stems) > 1 and (None in splits or len(set(splits)) != 1):
        return f"it holds {len(stems)} recordings, not the numbered files of one bag"
    return None
