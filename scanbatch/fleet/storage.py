"""Where a fleet's recordings are: local paths, or URLs of any fsspec protocol (``s3://bucket/prefix/`` through
s3fs, the ``s3`` extra; endpoint and credentials from the usual AWS variables, ``AWS_ENDPOINT_URL`` among them).

A Store lists, globs and describes files; an object store also reads an MCAP file with ranged reads
(``open_ranged``), downloads a recording to a local temporary (``fetch``: ROS1 bags and ROS 2 bags), and uploads
an output written locally (``put``: each file appears only complete, a ROS 2 bag's metadata.yaml last).
"""

from __future__ import annotations

import contextlib
import glob as globbing
import os
import posixpath
import shutil
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from scanbatch.errors import OutputError, ScanbatchError

GLOB_CHARS = frozenset("*?[")
RANGED_BLOCK = 8 << 20  # bytes per ranged read of an MCAP object (read ahead as the reader goes)


def is_url(text: str) -> bool:
    return "://" in text and not text.startswith("file://")


def local_path(text: str) -> str:
    """A ``file://`` URL as a path; anything else as it is."""
    return text.removeprefix("file://")


@dataclass(frozen=True)
class Entry:
    """A file: its path in its store, its size, and what tells that it changed (mtime in ns, or an ETag)."""

    path: str
    size: int
    stamp: str


class Store:
    """The local file system; RemoteStore is the same over fsspec."""

    protocol = ""
    sep = os.sep

    def url(self, path: str) -> str:
        """The path as the user would write it (for messages, results and the manifest)."""
        return path

    def strip(self, text: str) -> str:
        """An INPUT or OUTDIR as a path in this store."""
        return local_path(text)

    def join(self, *parts: str) -> str:
        return os.path.join(*parts)

    def parent(self, path: str) -> str:
        return os.path.dirname(os.path.normpath(path)) or "."

    def name(self, path: str) -> str:
        return os.path.basename(os.path.normpath(path))

    def relative(self, path: str, root: str) -> str:
        """``path`` below ``root``, with / between its parts."""
        return Path(os.path.relpath(path, root)).as_posix()

    def common(self, paths: list[str]) -> str:
        return os.path.commonpath([os.path.abspath(p) for p in paths])

    def kind(self, path: str) -> str | None:
        """'file', 'dir', or None when nothing is there."""
        try:
            mode = os.stat(path).st_mode
        except FileNotFoundError:
            return None
        except OSError as err:
            raise storage_error(err, path) from None
        return "dir" if stat.S_ISDIR(mode) else "file"

    def entry(self, path: str) -> Entry:
        try:
            found = os.stat(path)
        except OSError as err:
            raise storage_error(err, path) from None
        return Entry(path, found.st_size, str(found.st_mtime_ns))

    def files(self, folder: str) -> list[Entry]:
        """Every file below ``folder``, hidden ones (``.name``: scanbatch's temporaries, its manifest) and folders
        reached through a symbolic link (loops) aside."""
        found = []
        for top, folders, names in os.walk(folder, onerror=_raise):
            folders[:] = sorted(f for f in folders if not f.startswith("."))
            for name in sorted(names):
                if not name.startswith("."):
                    with contextlib.suppress(FileNotFoundError):  # gone meanwhile
                        found.append(self.entry(os.path.join(top, name)))
        return found

    def glob(self, pattern: str) -> list[str]:
        return sorted(globbing.glob(pattern, recursive=True))

    def real(self, path: str) -> str:
        """What tells two spellings of one file apart from two files (symbolic links, ``..``)."""
        return os.path.realpath(path)


def _raise(err: OSError) -> None:
    raise storage_error(err, err.filename or "")


class RemoteStore(Store):
    """An fsspec file system (s3://, gs://, memory://, ...): folders are prefixes, files are objects."""

    sep = "/"

    def __init__(self, url: str) -> None:
        self.protocol = url.split("://", 1)[0]
        try:
            import fsspec

            self.fs = fsspec.filesystem(self.protocol)
        except ImportError as err:
            raise ScanbatchError(
                f"{url}: object storage needs fsspec and its {self.protocol} protocol ({err}); "
                "install scanbatch's s3 extra: pip install 'scanbatch[s3]'"
            ) from None
        except ValueError as err:
            raise ScanbatchError(f"{url}: {err}") from None

    def url(self, path: str) -> str:
        return f"{self.protocol}://{path}"

    def strip(self, text: str) -> str:
        from fsspec.core import url_to_fs

        return str(url_to_fs(text)[1]).rstrip("/")

    def join(self, *parts: str) -> str:
        return posixpath.join(*[p.strip("/") if i else p.rstrip("/") for i, p in enumerate(parts)])

    def parent(self, path: str) -> str:
        return posixpath.dirname(path.rstrip("/"))

    def name(self, path: str) -> str:
        return posixpath.basename(path.rstrip("/"))

    def relative(self, path: str, root: str) -> str:
        return posixpath.relpath(path, root) if root else path

    def common(self, paths: list[str]) -> str:
        return posixpath.commonpath(paths) if len(paths) > 1 else paths[0]

    def kind(self, path: str) -> str | None:
        with self.errors(path):
            try:
                info = self.fs.info(path)
            except FileNotFoundError:
                bucket = path.strip("/").split("/", 1)[0]
                if bucket == path.strip("/") or not self.fs.exists(bucket):
                    raise FileNotFoundError("no such bucket") from None
                return None
        return "dir" if info.get("type") == "directory" else "file"

    def entry(self, path: str) -> Entry:
        with self.errors(path):
            return self._entry(path, self.fs.info(path))

    def _entry(self, path: str, info: dict[str, Any]) -> Entry:
        stamp = info.get("ETag") or info.get("etag") or info.get("mtime") or info.get("LastModified") or ""
        return Entry(path, int(info.get("size") or 0), str(stamp).strip('"'))

    def files(self, folder: str) -> list[Entry]:
        with self.errors(folder):
            found = self.fs.find(folder, detail=True, withdirs=False)
        below = folder.rstrip("/") + "/"
        entries = []
        for path, info in sorted(found.items()):
            inner = path[len(below) :] if path.startswith(below) else path
            if not any(part.startswith(".") for part in inner.split("/")):
                entries.append(self._entry(path, info))
        return entries

    def glob(self, pattern: str) -> list[str]:
        with self.errors(pattern):
            return sorted(self.fs.glob(pattern))

    def real(self, path: str) -> str:
        return self.url(path)

    def refresh(self) -> None:
        """Forget cached listings (after writing, before looking again)."""
        self.fs.invalidate_cache()

    def open_ranged(self, path: str) -> IO[bytes]:
        """An object opened for reading in ranges, read ahead as the reader goes (no download first)."""
        with self.errors(path):
            return self.fs.open(path, "rb", block_size=RANGED_BLOCK, cache_type="readahead")

    def head(self, path: str, size: int = 16) -> bytes:
        with self.errors(path):
            return self.fs.cat_file(path, start=0, end=size)

    def fetch(self, path: str, into: Path, folder: bool) -> Path:
        """Download a file (or every file of a folder, flat) into the local folder ``into``; return its path."""
        target = into / self.name(path)
        with self.errors(path):
            if folder:
                target.mkdir()
                for entry in self.files(path):
                    self.fs.get_file(entry.path, str(target / self.relative(entry.path, path)))
            else:
                self.fs.get_file(path, str(target))
        return target

    def put(self, local: Path, path: str) -> None:
        """Upload a file, or a folder's files with its metadata.yaml last, each appearing only whole (a PUT, or
        a multipart upload completed at the end). Files of a ROS 2 bag replaced here that the new one lacks are
        removed once the new one is complete."""
        with self.errors(path, writing=True):
            if local.is_dir():
                before = {e.path for e in self.files(path)} if self.kind(path) == "dir" else set()
                files = sorted(local.rglob("*"), key=lambda p: (p.name == "metadata.yaml", p.name))
                written = set()
                for file in files:
                    if file.is_file():
                        target = self.join(path, file.relative_to(local).as_posix())
                        self.fs.put_file(str(file), target)
                        written.add(target)
                for stale in sorted(before - written):
                    self.fs.rm_file(stale)
            else:
                self.fs.put_file(str(local), path)
        self.refresh()

    def write_bytes(self, path: str, data: bytes) -> None:
        with self.errors(path, writing=True):
            self.fs.pipe_file(path, data)

    def read_bytes(self, path: str) -> bytes | None:
        with self.errors(path):
            try:
                return self.fs.cat_file(path)
            except FileNotFoundError:
                if "/" not in path.strip("/"):
                    raise
                return None

    @contextlib.contextmanager
    def errors(self, path: str, writing: bool = False) -> Iterator[None]:
        """The object store's failures as one line each (see storage_error)."""
        try:
            yield
        except ScanbatchError:
            raise
        except Exception as err:
            raise storage_error(err, self.url(path), writing) from None


def storage_error(err: BaseException, where: str, writing: bool = False) -> ScanbatchError:
    """One line for a failure to reach, list, read or write ``where``: a path or bucket that does not exist and
    access denied are the user's to mend (exit 2), and so is an object store that cannot be reached before any
    work; a failed upload of a finished output is a write that failed (exit 1)."""
    text = str(err).strip() or type(err).__name__
    if "://" not in where:  # the local file system, said as scanbatch filter says it
        if isinstance(err, PermissionError):
            return ScanbatchError(f"{where}: permission denied")
        if isinstance(err, FileNotFoundError):
            return ScanbatchError(f"{where}: no such file or directory")
        return (OutputError if writing else ScanbatchError)(f"{where}: {getattr(err, 'strerror', None) or text}")
    scheme, rest = where.split("://", 1)
    if isinstance(err, PermissionError):
        return ScanbatchError(f"{where}: access denied ({text})")
    if isinstance(err, FileNotFoundError):
        if "bucket" in text.lower():
            return ScanbatchError(f"{scheme}://{rest.split('/', 1)[0]}: no such bucket")
        return ScanbatchError(f"{where}: no such file or directory")
    kind = OutputError if writing else ScanbatchError
    return kind(f"{where}: {'writing failed' if writing else 'cannot be read'} ({type(err).__name__}: {text})")


def store_for(location: str) -> Store:
    return RemoteStore(location) if is_url(location) else Store()


def remove(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
