"""Renames that never replace what they were not meant to: the last step of writing an output.

``place`` moves a finished output to a name that must be free (a dangling symlink counts as taken), and
``exchange`` swaps two paths in one step. Linux gives both as renameat2 (RENAME_NOREPLACE,
RENAME_EXCHANGE). Where it is missing (another system, a filesystem without the flags) ``place`` falls
back on what cannot replace either: a file is hard-linked to the new name and then unlinked (or, with
no hard links there, the name is reserved by an exclusive create), a folder is moved onto an empty
folder made for it by mkdir (mkdir fails on a taken name, and a rename onto a folder that is no
longer empty fails); ``exchange`` then says it cannot, and the caller moves the old one aside first.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import stat
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

_AT_FDCWD = -100
_RENAME_NOREPLACE = 1
_RENAME_EXCHANGE = 2
_NO_HARD_LINKS = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK, errno.ENOSYS}


class Identity(NamedTuple):
    """What a directory entry is (device, inode, type) and how it was last changed, as lstat tells."""

    dev: int
    ino: int
    kind: int
    size: int
    mtime_ns: int
    ctime_ns: int

    @classmethod
    def of(cls, result: os.stat_result) -> Identity:
        return cls(
            result.st_dev,
            result.st_ino,
            stat.S_IFMT(result.st_mode),
            result.st_size,
            result.st_mtime_ns,
            result.st_ctime_ns,
        )

    def same_object(self, other: Identity | None) -> bool:
        return other is not None and (self.dev, self.ino) == (other.dev, other.ino)


def identity(path: Path) -> Identity | None:
    """The entry at ``path`` itself (a symlink is not followed); None when nothing is there."""
    try:
        return Identity.of(os.lstat(path))
    except (FileNotFoundError, NotADirectoryError):
        return None


def _load_renameat2() -> Callable[..., int] | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # a libc older than glibc 2.28, or none to load
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


_renameat2 = _load_renameat2()


def _rename2(source: Path, target: Path, flags: int) -> bool:
    """renameat2 with ``flags``; False where the kernel or the filesystem does not have it."""
    if _renameat2 is None:
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(source), _AT_FDCWD, os.fsencode(target), flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS):
        return False
    raise OSError(code, os.strerror(code), str(source), None, str(target))


def place(source: Path, target: Path) -> None:
    """Move ``source`` to ``target``; FileExistsError (nothing moved) when anything is at ``target``."""
    if _rename2(source, target, _RENAME_NOREPLACE):
        return
    if stat.S_ISDIR(os.lstat(source).st_mode):
        os.mkdir(target)
        try:
            os.rename(source, target)  # replaces only the empty folder just made
        except OSError:
            with contextlib.suppress(OSError):
                os.rmdir(target)
            raise
        return
    try:
        os.link(source, target, follow_symlinks=False)
    except OSError as err:
        if err.errno not in _NO_HARD_LINKS:
            raise
        os.close(os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))  # no hard links on this filesystem
        os.rename(source, target)
        return
    os.unlink(source)


def exchange(first: Path, second: Path) -> bool:
    """Swap two existing entries in one step; False where this system or filesystem cannot."""
    return _rename2(first, second, _RENAME_EXCHANGE)
