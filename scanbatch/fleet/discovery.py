"""INPUT... -> the recordings of a fleet: files, ROS 2 bag folders (one recording each), folders searched
recursively, and globs (also on URLs, for a pattern the shell did not expand).

An INPUT named explicitly is a recording whatever its name (its content tells its format when it is read): a
file, or a folder that is one ROS 2 bag (a ``metadata.yaml``, or the storage files of one bag, as ``scanbatch
filter`` takes it); a storage file inside a bag stands for its bag. Any other folder is searched: a folder holding
a ``metadata.yaml`` is a ROS 2 bag and is not searched further, a folder of ``.db3`` files of one bag without
``metadata.yaml`` is one too, and every other ``.mcap``, ``.bag`` and ``.db3`` file is a recording of its own.
Hidden entries (``.name``) are passed over, and so are folders reached through a symbolic link.
"""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from dataclasses import dataclass

from scanbatch.errors import ScanbatchError, UnreadableInputError
from scanbatch.fleet.storage import GLOB_CHARS, Entry, Store, is_url, store_for

RECORDING_SUFFIXES = (".mcap", ".bag", ".db3")
_SPLIT = re.compile(r"(?P<stem>.*)_\d+")


@dataclass(frozen=True)
class Found:
    """One recording: its path in its store, whether it is a ROS 2 bag folder, its size, what tells that it changed
    (its files' sizes and times, or ETags), and the folder its INPUT named, below which its path is mirrored."""

    path: str
    folder: bool
    size: int
    stamp: str
    root: str


@dataclass
class Discovery:
    """What the INPUTs name: the store they are in, the recordings (each once, in the order met), the folders
    searched, and a note for each INPUT folder that holds no recording."""

    store: Store
    recordings: list[Found]
    searched: list[str]
    notes: list[str]


def discover(inputs: list[str]) -> Discovery:
    """The recordings the INPUTs name (see the module's rules). Raises ScanbatchError (exit 2) for an INPUT that
    does not exist, a glob that matches nothing, or INPUTs in different stores; UnreadableInputError (exit 3) when
    no recording is found."""
    if not inputs:
        raise ScanbatchError("no INPUT given")
    schemes = {text.split("://", 1)[0] if is_url(text) else "" for text in inputs}
    if len(schemes) > 1:
        raise ScanbatchError(
            "INPUTs in different places (" + ", ".join(sorted(s + "://" if s else "local" for s in schemes)) + "): "
            "one run takes recordings from one file system or object store"
        )
    store = store_for(inputs[0])
    found = Discovery(store, [], [], [])
    seen: set[str] = set()
    for text in inputs:
        before = len(found.recordings)
        for recording in _named(store, store.strip(text), text, found.searched):
            if (real := store.real(recording.path)) not in seen:
                seen.add(real)
                found.recordings.append(recording)
        if len(found.recordings) == before:
            found.notes.append(f"{text}: holds no recording (.mcap, .bag, ROS 2 bag)")
    if not found.recordings:
        raise UnreadableInputError(f"{', '.join(inputs)}: no recording found (.mcap, .bag, ROS 2 bag)")
    return found


def _named(store: Store, path: str, text: str, searched: list[str]) -> list[Found]:
    kind = store.kind(path)
    if kind is None and GLOB_CHARS & set(path):
        matches = [m for m in store.glob(path) if not store.name(m).startswith(".")]
        if not matches:
            raise ScanbatchError(f"{text}: matches nothing")
        return [recording for match in matches for recording in _named(store, match, match, searched)]
    if kind is None:
        raise ScanbatchError(f"{text}: no such file or directory")
    if kind == "file":
        parent = store.parent(path)
        if path.endswith((".db3", ".mcap")) and store.kind(store.join(parent, "metadata.yaml")) == "file":
            return [_bag(store, parent, store.files(parent), store.parent(parent))]  # a storage file: its bag
        entry = store.entry(path)
        return [Found(path, False, entry.size, entry.stamp, parent)]
    entries = store.files(path)
    names = [store.relative(e.path, path) for e in entries]
    if "metadata.yaml" in names or _one_bag([n for n in names if "/" not in n], (".db3", ".mcap")):
        return [_bag(store, path, entries, store.parent(path))]
    searched.append(path)
    return _search(store, path, entries)


def _search(store: Store, root: str, entries: list[Entry]) -> list[Found]:
    """The recordings among the files below ``root`` (see the module's rules)."""
    by_folder: dict[str, list[Entry]] = defaultdict(list)
    for entry in entries:
        by_folder[store.parent(entry.path)].append(entry)
    bags = {folder for folder, files in by_folder.items() if any(store.name(e.path) == "metadata.yaml" for e in files)}
    bags |= {f for f, files in by_folder.items() if _one_bag([store.name(e.path) for e in files], (".db3",))}
    found = []
    for folder in sorted(by_folder):
        if any(folder == bag or _inside(store, folder, bag) for bag in bags):
            if folder in bags:
                inner = [e for e in entries if e.path.startswith(folder + store.sep)]
                found.append(_bag(store, folder, inner, root))
            continue
        for entry in by_folder[folder]:
            if entry.path.endswith(RECORDING_SUFFIXES):
                found.append(Found(entry.path, False, entry.size, entry.stamp, root))
    return found


def _inside(store: Store, folder: str, bag: str) -> bool:
    return folder.startswith(bag.rstrip(store.sep) + store.sep)


def _one_bag(names: list[str], storage: tuple[str, ...]) -> bool:
    """Whether a folder's files (without metadata.yaml) are one bag's: storage files of one kind, one file or the
    numbered splits name_0, name_1, ... of one name, and no other recording beside them."""
    recordings = [n for n in names if n.endswith(RECORDING_SUFFIXES)]
    files = [n for n in recordings if n.endswith(storage)]
    if not files or len(files) != len(recordings) or len({n.rsplit(".", 1)[1] for n in files}) != 1:
        return False
    stems = {m["stem"] if (m := _SPLIT.fullmatch(n.rsplit(".", 1)[0])) else None for n in files}
    return len(files) == 1 or (len(stems) == 1 and None not in stems)


def _bag(store: Store, folder: str, entries: list[Entry], root: str) -> Found:
    """A ROS 2 bag folder: its size is its files', its stamp a digest of their names, sizes and stamps."""
    digest = hashlib.sha256()
    for entry in sorted(entries, key=lambda e: e.path):
        digest.update(f"{store.relative(entry.path, folder)}\0{entry.size}\0{entry.stamp}\n".encode())
    return Found(folder, True, sum(e.size for e in entries), digest.hexdigest()[:32], root)


def folder_identity(store: Store, folder: str, entries: list[Entry]) -> str:
    """A folder's fingerprint from its files (see fingerprint)."""
    return identity(_bag(store, folder, entries, ""))


def fingerprint(store: Store, path: str) -> str | None:
    """What tells that the file or folder at ``path`` is still the one seen (None: nothing is there): its size and
    stamp, or a folder's digest of its files' names, sizes and stamps."""
    kind = store.kind(path)
    if kind is None:
        return None
    if kind == "file":
        return identity(store.entry(path))
    return folder_identity(store, path, store.files(path))


def identity(found: Found | Entry) -> str:
    return f"{found.size}:{found.stamp}"
