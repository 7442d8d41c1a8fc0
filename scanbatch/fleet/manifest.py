"""What a fleet has done, kept beside its outputs, so that a rerun of the same command skips what is done, redoes
what is stale, and goes on where an interrupted run stopped.

OUTDIR/.scanbatch-manifest/ holds JSON-lines files, one or more per run; each line is about one output (its path
below OUTDIR): ``started`` before its recording is given to a worker, ``done`` once its output is in place, with
what it was made from (the input's path and identity: size and mtime, or ETag; the chains and options as
``RecordingOptions.job_key``, which includes scanbatch's version), the output's identity, exit code, warnings
and summary. The last line about an output wins. Locally a run appends to its own file line by line (and holds
an flock on OUTDIR, so that two runs never write into one OUTDIR at once); in object storage, where nothing can
be appended, a run uploads a new part every few seconds with the lines since the last. Each run begins by merging
the parts into one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from dataclasses import dataclass
from typing import IO, Any

from scanbatch.errors import ScanbatchError
from scanbatch.fleet.storage import RemoteStore, Store
from scanbatch.version import __version__

FOLDER = ".scanbatch-manifest"
UPLOAD_EVERY = 5.0  # seconds between the parts of a run writing into object storage

try:
    import fcntl
except ImportError:  # not POSIX: no lock; two runs into one OUTDIR are the user's to avoid
    fcntl = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Entry:
    output: str  # below OUTDIR, / between its parts
    state: str  # started | done
    input: str = ""
    input_id: str = ""
    job: str = ""
    output_id: str | None = None
    exit_code: int = 0
    summary: dict[str, Any] | None = None
    warnings: tuple[str, ...] = ()
    version: str = __version__  # for people reading it (the job key holds it too)

    def done_from(self, input: str, input_id: str, job: str) -> bool:
        """Whether this is a finished output made from that input with that job."""
        return self.state == "done" and (self.input, self.input_id, self.job) == (input, input_id, job)


class Manifest:
    """The manifest of one OUTDIR, open for one run (a context manager)."""

    def __init__(self, store: Store, outdir: str) -> None:
        self.store = store
        self.folder = store.join(outdir, FOLDER)
        self.entries: dict[str, Entry] = {}
        self._pending: list[str] = []  # lines not yet in object storage
        self._part = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
        self._parts = 0
        self._uploaded = time.monotonic()
        self._lock: int | None = None
        self._file: IO[str] | None = None
        self._outdir = outdir

    def __enter__(self) -> Manifest:
        if isinstance(self.store, RemoteStore):
            self._open_remote()
        else:
            self._open_local()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reading and deciding ----------------------------------------------------------------------------------

    def _read(self, lines: str) -> None:
        for line in lines.splitlines():
            with contextlib.suppress(ValueError, TypeError, KeyError):  # a line cut off (power loss): not taken
                data = json.loads(line)
                data["warnings"] = tuple(data.get("warnings", ()))
                entry = Entry(**data)
                self.entries[entry.output] = entry

    def lookup(self, output: str) -> Entry | None:
        return self.entries.get(output)

    # -- writing -----------------------------------------------------------------------------------------------

    def started(self, output: str, input: str, input_id: str, job: str) -> None:
        self._write(Entry(output, "started", input, input_id, job))

    def done(self, entry: Entry) -> None:
        self._write(entry)

    def _write(self, entry: Entry) -> None:
        self.entries[entry.output] = entry
        line = _line(entry)
        if self._file is not None:
            self._file.write(line)
            self._file.flush()
        else:
            self._pending.append(line)
            if time.monotonic() - self._uploaded > UPLOAD_EVERY:
                self.flush()

    def flush(self) -> None:
        """Object storage: upload the lines written since the last part as a new part."""
        if self._pending and isinstance(self.store, RemoteStore):
            self._parts += 1
            name = self.store.join(self.folder, f"{self._part}-{self._parts:05d}.jsonl")
            self.store.write_bytes(name, "".join(self._pending).encode())
            self._pending.clear()
        self._uploaded = time.monotonic()

    def close(self) -> None:
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    # -- the two kinds of storage ------------------------------------------------------------------------------

    def _open_local(self) -> None:
        try:
            os.makedirs(self.folder, exist_ok=True)
            self._lock = os.open(self._outdir, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError as err:
            raise ScanbatchError(f"OUTDIR {self._outdir}: cannot write into it ({err.strerror or err})") from None
        if fcntl is not None:
            try:
                fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self.close()
                raise ScanbatchError(f"OUTDIR {self._outdir}: another scanbatch run is writing into it") from None
            except OSError:
                pass  # no locks on this file system
        parts = sorted(name for name in os.listdir(self.folder) if name.endswith(".jsonl"))
        for name in parts:
            with open(os.path.join(self.folder, name), encoding="utf-8", errors="replace") as stream:
                self._read(stream.read())
        merged = os.path.join(self.folder, f"{self._part}-00000.jsonl")
        if len(parts) > 1:  # merge: one line per output, written before the parts it replaces are removed
            with open(merged + ".tmp", "w", encoding="utf-8") as stream:
                stream.writelines(_line(e) for e in self.entries.values())
            os.replace(merged + ".tmp", merged)
            for name in parts:
                if name != os.path.basename(merged):
                    os.unlink(os.path.join(self.folder, name))
        self._file = open(merged, "a", encoding="utf-8")  # noqa: SIM115 (open for the whole run)

    def _open_remote(self) -> None:
        store = self.store
        assert isinstance(store, RemoteStore)
        parts = [e.path for e in store.files(self.folder)] if store.kind(self.folder) == "dir" else []
        for path in parts:
            data = store.read_bytes(path)
            if data is not None:
                self._read(data.decode("utf-8", "replace"))
        # a first part now: checks that OUTDIR can be written before any work, and merges the parts read
        self._parts += 1
        merged = store.join(self.folder, f"{self._part}-{self._parts:05d}.jsonl")
        store.write_bytes(merged, "".join(_line(e) for e in self.entries.values()).encode())
        for path in parts:
            with contextlib.suppress(ScanbatchError):
                store.fs.rm_file(path)
        store.refresh()


def _line(entry: Entry) -> str:
    data = {k: v for k, v in dataclasses.asdict(entry).items() if v not in (None, (), "")}
    return json.dumps(data, separators=(",", ":"), sort_keys=True) + "\n"
