"""Outputs that appear only when complete, and only where nothing else appeared meanwhile.

An output is written in a hidden folder beside it, ``.NAME.scanbatch-PID`` (locked for as long as the run
lives), and moved into place by a rename that cannot replace anything (scanbatch.io.paths.rename). With
``--force`` the entry found at the start (scanbatch.io.paths.destination) is retired only if it is still the
very same one: same device, inode, size and times. SIGINT and SIGTERM wait while the output is moved
into place and while the temporary is removed, so that an interrupt leaves either no output or a whole
one, and no temporary. Temporaries left by runs that died (SIGKILL, power loss) are removed by the next
run writing into the same folder; those of a live process never are.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

from scanbatch.errors import OutputError, ScanbatchError
from scanbatch.io.paths.destination import TEMPORARY_NAME, Destination
from scanbatch.io.paths.rename import exchange, identity, place

try:
    import fcntl
except ImportError:  # not POSIX: temporaries are told live by their process id alone
    fcntl = None  # type: ignore[assignment]

_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EFBIG}


@contextlib.contextmanager
def atomic_output(destination: Destination) -> Iterator[Path]:
    """Yield a temporary path beside the destination; on success it is moved into place, else removed.

    The temporary keeps the output's own name inside the hidden folder, so writers that name their files
    after the output (rosbag2 names its storage file after the bag directory) write the final names.
    """
    remove_stale_temporaries(destination.place.parent)
    with held_signals():  # an interrupt between creating the temporary and the try below would leave it
        scratch = _Scratch(destination)
    temporary = scratch.path / destination.place.name
    try:
        yield temporary
        with held_signals():
            _commit(temporary, destination, scratch.path)
            destination.complete = True
            scratch.remove()
    except BaseException as err:
        with held_signals():
            scratch.remove()
        if isinstance(err, OSError) and err.filename and str(err.filename).startswith(str(scratch.path)):
            err.filename = destination.path  # say OUTPUT, not the hidden temporary
        raise


def _commit(temporary: Path, destination: Destination, scratch: Path) -> None:
    """Move the finished temporary into place, replacing only what was found there at the start."""
    target, found = destination.place, destination.found
    now = identity(target)
    if found is None or now is None:  # nothing was there, or what was is gone: replace nothing
        _place(temporary, destination)
        return
    if now != found:
        raise _changed(destination)
    if exchange(temporary, target):  # one step; the old one is now at the temporary's name
        if not found.same_object(identity(temporary)):  # swapped in the instant before the exchange
            exchange(temporary, target)
            raise _changed(destination)
        return
    retired = scratch / f"{target.name}.old"
    os.rename(target, retired)  # into our own folder, under a name nothing has: replaces nothing
    if not found.same_object(identity(retired)):
        place(retired, target)
        raise _changed(destination)
    _place(temporary, destination)


def _place(temporary: Path, destination: Destination) -> None:
    try:
        place(temporary, destination.place)
    except FileExistsError:
        raise ScanbatchError(
            f"{destination.label} appeared while this run was writing it (another run?); it is left as it is, "
            "and this run's result was discarded"
        ) from None


def _changed(destination: Destination) -> ScanbatchError:
    return ScanbatchError(
        f"{destination.label} changed while this run was writing it (another run?); it is left as it is, "
        "and this run's result was discarded"
    )


class _Scratch:
    """The hidden folder ``.NAME.scanbatch-PID`` beside the output, locked (flock) while this run lives."""

    def __init__(self, destination: Destination) -> None:
        self.path = destination.place.with_name(f".{destination.place.name}.scanbatch-{os.getpid()}")
        self._lock: int | None = None
        try:
            try:
                os.mkdir(self.path)
            except FileExistsError:  # left by a process that had this id before
                if _live(self.path, os.getpid(), own_pid=True):
                    raise ScanbatchError(f"{destination.label}: another run is writing it ({self.path})") from None
                shutil.rmtree(self.path, ignore_errors=True)
                os.mkdir(self.path)
            self._lock = os.open(self.path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            if fcntl is not None:
                with contextlib.suppress(OSError):  # no locks here (some network filesystems): the process id tells
                    fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            self.remove()
            reason = err.strerror or str(err)
            where = destination.place.parent
            kind = OutputError if err.errno in _FULL else ScanbatchError
            raise kind(f"{destination.label}: cannot create {destination.what} in {where} ({reason})") from None

    def remove(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None
        shutil.rmtree(self.path, ignore_errors=True)


def remove_stale_temporaries(folder: Path) -> None:
    """Remove the ``.NAME.scanbatch-PID`` folders in ``folder`` whose process is gone and whose lock is free."""
    try:
        with os.scandir(folder) as scan:
            entries = list(scan)
    except OSError:
        return
    for entry in entries:
        match = TEMPORARY_NAME.fullmatch(entry.name)
        if match and entry.is_dir(follow_symlinks=False) and not _live(Path(entry.path), int(match["pid"])):
            shutil.rmtree(entry.path, ignore_errors=True)


def _live(folder: Path, pid: int, own_pid: bool = False) -> bool:
    """Whether a temporary folder belongs to a live run: its process exists (``own_pid``: we are that
    process, so only the lock can tell), or its lock is held (a run in another PID namespace)."""
    if not own_pid:
        try:
            os.kill(pid, 0)
            return True
        except ProcessLookupError:
            pass
        except (PermissionError, OverflowError, ValueError):
            return True  # someone else's process, or no process id we can ask about: leave it
    if fcntl is None:
        return False
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done, then arrive as they would have (main thread only: only
    there can Python handle them)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(signum)
        if handler is not None:  # None: installed outside Python, cannot be put back
            previous[signum] = handler
            signal.signal(signum, lambda number, frame: caught.append(number))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for number in dict.fromkeys(caught):
            signal.raise_signal(number)
