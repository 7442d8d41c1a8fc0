"""What a worker does with one recording of a fleet (in a local worker process or on a Dask worker): bring the
input within reach, filter it through the adapter, put the output in place, and say how it went.

Object storage: an MCAP object is read with ranged reads; ROS1 bags and ROS 2 bags are downloaded to a local
temporary first; an output is written locally and uploaded once whole. Every failure a recording can meet ends
in its Outcome (a one-line error and the exit code ``scanbatch filter`` would give it), never in an exception,
but an interrupt: SIGINT or SIGTERM stop the job, its temporaries are removed, and the interrupt goes on up.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import resource
import signal
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from scanbatch.errors import EXIT_DAMAGED, EXIT_TOO_CHANGED, EXIT_USAGE, Interrupted, ScanbatchError
from scanbatch.fleet import adapter
from scanbatch.fleet.discovery import fingerprint
from scanbatch.fleet.options import RecordingOptions
from scanbatch.fleet.storage import RemoteStore, Store, remove, store_for

MCAP_MAGIC = b"\x89MCAP0\r\n"
RELEASE_AFTER = 16 << 20  # input bytes past which a worker gives its freed memory back (10 ms; not per tiny file)


@dataclass(frozen=True)
class Task:
    """One recording to filter: where it is and where its output goes (as URLs, or local paths), and how."""

    input: str
    folder: bool  # a ROS 2 bag folder
    output: str
    options: RecordingOptions
    replace: bool = False  # what is at ``output`` may be replaced (--force, or an output of an earlier run)
    size: int = 0  # the input's bytes (progress; the largest go first)


@dataclass
class Outcome:
    """How one recording went: its exit code (0, or what ``scanbatch filter`` would exit with), the error, the
    run summary as data (``scanbatch filter --json``'s fields), warnings, and the worker that ran it."""

    input: str
    output: str
    exit_code: int = 0
    error: str | None = None
    summary: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    output_stamp: str | None = None  # what tells that the output is still the one written (see the manifest)
    seconds: float = 0.0
    worker: str = ""
    peak_rss: int = 0  # the worker process's peak RSS so far, in bytes


_busy = False  # a recording is being filtered: a signal interrupts it (otherwise it ends the idle worker)
_stopped: int | None = None  # the signal that interrupted it: whatever the job then raises is that interrupt, and
# the worker starts no other recording


def init_worker() -> None:
    """A local worker process: SIGTERM (and SIGINT, which the terminal sends the whole group) interrupt the
    recording under way, whose temporaries are then removed; an idle worker just ends. On Linux the worker also
    ends when the process that started the pool is gone (SIGKILL), instead of going on alone."""

    def stop(signum: int, frame: Any) -> None:
        global _stopped
        if _busy:
            _stopped = signum
            raise Interrupted(signum)
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def run_task(task: Task) -> Outcome:
    """Filter one recording (see the module's docstring)."""
    global _busy, _stopped
    outcome = Outcome(task.input, task.output, worker=f"{socket.gethostname()}:{os.getpid()}")
    started = time.perf_counter()
    if _stopped is not None:  # interrupted before: the run is stopping; a recording still queued here waits
        raise Interrupted(_stopped)
    _busy = True
    try:
        _run(task, outcome)
    except Exception as err:
        if _stopped is not None:  # the interrupt, met inside a lock or a thread's join, became another error
            raise Interrupted(_stopped) from None
        outcome.exit_code, outcome.error = _failure(err, task)
    finally:
        _busy = False
        outcome.seconds = time.perf_counter() - started
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        outcome.peak_rss = peak if sys.platform == "darwin" else peak * 1024  # bytes on macOS, else KiB
        if task.size > RELEASE_AFTER:
            _release_memory()
    return outcome


def _failure(err: Exception, task: Task) -> tuple[int, str]:
    """The exit code and the one line ``scanbatch filter`` gives a recording that failed so."""
    if isinstance(err, ScanbatchError):
        return err.exit_code, str(err)
    if isinstance(err, PermissionError):
        return EXIT_USAGE, f"{err.filename or task.input}: permission denied"
    if isinstance(err, MemoryError):
        return EXIT_DAMAGED, "ran out of memory while filtering it; nothing was written"
    if isinstance(err, OSError):
        where = f"{err.filename}: " if err.filename else ""
        return EXIT_DAMAGED, f"{where}{err.strerror or err}"
    if os.environ.get("SCANBATCH_DEBUG"):
        raise err
    return EXIT_DAMAGED, f"internal error ({type(err).__name__}: {err}); SCANBATCH_DEBUG=1 shows where"


def _run(task: Task, outcome: Outcome) -> None:
    source_store, out_store = store_for(task.input), store_for(task.output)
    source_path, out_path = source_store.strip(task.input), out_store.strip(task.output)
    remote = isinstance(source_store, RemoteStore) or isinstance(out_store, RemoteStore)
    with _staging(remote) as staging:
        with _source(source_store, source_path, task.folder, staging) as source:
            if isinstance(out_store, RemoteStore):
                output = str(staging / "out" / out_store.name(out_path))
                (staging / "out").mkdir()
            else:
                output = out_path
                os.makedirs(os.path.dirname(os.path.abspath(output)), exist_ok=True)
            staged = source if isinstance(source, str) and source != source_path else None
            try:
                summary = adapter.filter_one(source, task.input, output, task.options, force=task.replace)
            except ScanbatchError as err:
                if staged is None:
                    raise
                raise type(err)(str(err).replace(staged, task.input)) from None  # say the URL, not the temporary
            if staged is not None:
                summary.damage = [note.replace(staged, task.input) for note in summary.damage]
        if isinstance(out_store, RemoteStore):
            out_store.put(Path(output), out_path)
    summary.output = task.output
    outcome.summary = adapter.summary_dict(summary)
    outcome.output_stamp = fingerprint(out_store, out_path)
    outcome.warnings = [f"{task.input}: {note}" for note in (*summary.notes, *summary.damage)]
    outcome.exit_code, outcome.error = verdict(summary, task.options.max_changed)


def verdict(summary: Any, max_changed: float | None) -> tuple[int, str | None]:
    """The exit code of a recording that has its output, and why it is not 0: data lost (1), or --max-changed (4)."""
    if summary.data_lost:
        return EXIT_DAMAGED, "part of the input could not be read; its output holds everything that could"
    if max_changed is not None and (lines := adapter.over_limit(summary, max_changed)):
        return EXIT_TOO_CHANGED, "; ".join(lines) + " (its output is written)"
    return 0, None


@contextlib.contextmanager
def _staging(needed: bool) -> Any:
    if not needed:
        yield None
        return
    folder = Path(tempfile.mkdtemp(prefix="scanbatch-stage-"))
    try:
        yield folder
    finally:
        remove(folder)


@contextlib.contextmanager
def _source(store: Store, path: str, folder: bool, staging: Path | None) -> Any:
    """The recording as the adapter takes it: a local path, or an MCAP object opened for ranged reads; any other
    object (a ROS1 bag, a ROS 2 bag's files) is downloaded into ``staging`` first."""
    if not isinstance(store, RemoteStore):
        yield path
        return
    assert staging is not None
    if not folder and store.head(path, len(MCAP_MAGIC)) == MCAP_MAGIC:
        stream: IO[bytes] = store.open_ranged(path)
        try:
            yield stream
        finally:
            stream.close()
        return
    (staging / "in").mkdir()
    yield str(store.fetch(path, staging / "in", folder))


def _release_memory() -> None:
    """Hand what the recording used back to the system, so that a reused worker stays as small as a fresh one."""
    gc.collect()
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).malloc_trim(0)
