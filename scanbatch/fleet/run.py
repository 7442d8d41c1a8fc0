"""``filter_recordings``: ``scanbatch filter INPUT... OUTDIR`` as a function, many recordings in one run.

Everything that can be checked before any work is: the chains and options (once, for every recording), the
scheduler, the INPUTs, where each output goes, OUTDIR (and that it can be written). Then every recording not done
before goes to a worker, the largest first; each is on its own (one that fails is reported, the others go on),
and each output is recorded in OUTDIR's manifest as it comes in place, so that an interrupted run loses nothing
that was finished and the same command goes on from there.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any

from scanbatch.errors import EXIT_USAGE, Interrupted, ScanbatchError
from scanbatch.fleet import adapter, runner
from scanbatch.fleet.discovery import discover, fingerprint, identity
from scanbatch.fleet.layout import Planned, plan
from scanbatch.fleet.manifest import Entry, Manifest
from scanbatch.fleet.options import RecordingOptions
from scanbatch.fleet.storage import RemoteStore, Store, store_for
from scanbatch.fleet.summary import FAILED, FILTERED, SKIPPED, FleetSummary, RecordingResult
from scanbatch.fleet.work import Outcome, Task, verdict

#: (recordings done, recordings to do, input bytes done, input bytes to do), after each recording of the run.
Progress = Callable[[int, int, int, int], None]
StaticTransform = tuple[str, str, float, float, float, float, float, float]


def filter_recordings(
    inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    outdir: str | os.PathLike[str],
    chain: adapter.ChainsSource,
    *,
    node: str | Mapping[str | None, str] | None = None,
    flavour: str | None = None,
    disable: Collection[str] = (),
    active: Mapping[str, str | Sequence[str]] | None = None,
    replay_params: bool = False,
    topics: Collection[str] = (),
    output_topics: Mapping[str, str] | None = None,
    replace: bool = False,
    format: str | None = None,
    storage: str | None = None,
    compression: str | None = None,
    batch_size: int = 256,
    max_chunk_size: int = 32 << 20,
    tf_topics: Sequence[str] = (),
    tf_static_topics: Sequence[str] = (),
    static_transforms: Sequence[StaticTransform] = (),
    tf_wait: float = 1.0,
    cloud_topic: str | Mapping[str | None, str] | None = None,
    cloud_frame: str | None = None,
    start: str | float | None = None,
    end: str | float | None = None,
    include_topics: Sequence[str] = (),
    exclude_topics: Sequence[str] = (),
    encoding: str | None = None,
    skip_unconvertible: bool = False,
    force: bool = False,
    strict: bool = False,
    max_changed: float | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    report: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    on_warning: Callable[[str], None] | None = None,
    on_result: Callable[[RecordingResult], None] | None = None,
    command: str | None = None,
) -> FleetSummary:
    """Filter every recording that ``inputs`` name (files, ROS 2 bag folders, folders searched recursively, globs;
    local paths or URLs such as ``s3://bucket/prefix/``) into ``outdir``, which mirrors their paths below their
    common folder (a URL too).

    The options are ``scanbatch.filter_recording``'s (``scanbatch filter``'s), for every recording; ``max_changed``
    is ``--max-changed`` (exit code 4 for a recording whose chain changed more). ``jobs`` worker processes (default:
    one per core), or the Dask cluster whose scheduler is at ``scheduler``. A recording done by an earlier run from
    the same input, chains, options and scanbatch version is skipped (``force`` redoes all). ``report``: a page
    with a row per recording. Warnings go to ``on_warning`` (else to Python's warnings); ``on_result`` hears of
    each recording as it ends, ``progress`` of the run's progress.

    Returns the FleetSummary: a RecordingResult per recording (``exit_code``: what ``scanbatch filter`` would give
    it) and the totals; ``exit_code`` is the worst. Raises ScanbatchError, before any work, for what makes the
    whole run impossible (a bad chain or option, an INPUT that does not exist, an unreachable scheduler, an
    OUTDIR or bucket that cannot be written, two recordings for one output); Interrupted when interrupted, after
    the recordings finished so far are recorded.
    """
    started = time.perf_counter()
    say = on_warning or _python_warning
    if jobs is not None and jobs < 1:
        raise ScanbatchError(f"--jobs {jobs}: give at least 1")
    if jobs is not None and scheduler:
        raise ScanbatchError("--jobs and --scheduler exclude each other (the cluster's workers decide)")
    pool = runner.open_pool(jobs, scheduler)  # first: a local pool's server then starts while the rest is read
    try:
        options = RecordingOptions(
            chains=adapter.read_chains(chain, node, flavour),
            flavour=flavour,
            disable=tuple(disable),
            active=tuple(
                (name, (spans,) if isinstance(spans, str) else tuple(spans)) for name, spans in (active or {}).items()
            ),
            replay_params=replay_params,
            topics=tuple(topics),
            output_topics=tuple((output_topics or {}).items()),
            replace=replace,
            format=format,
            storage=storage,
            compression=compression,
            batch_size=batch_size,
            max_chunk_size=max_chunk_size,
            tf_topics=tuple(tf_topics),
            tf_static_topics=tuple(tf_static_topics),
            static_transforms=tuple(tuple(t) for t in static_transforms),  # type: ignore[misc]
            tf_wait=tf_wait,
            cloud_topics=_clouds(cloud_topic),
            cloud_frame=cloud_frame,
            start=start,
            end=end,
            include_topics=tuple(include_topics),
            exclude_topics=tuple(exclude_topics),
            encoding=encoding,
            skip_unconvertible=skip_unconvertible,
            strict=strict,
            max_changed=max_changed,
        )
        notes = adapter.check_options(options)
        for note in notes:
            say(note)
        texts = [os.fspath(i) for i in ([inputs] if isinstance(inputs, (str, os.PathLike)) else inputs)]
        found = discover(texts)
        for note in found.notes:
            say(note)
        out = store_for(os.fspath(outdir))
        outdir_path = out.strip(os.fspath(outdir))
        planned = plan(found, out, outdir_path, format)
        page = _check_report(report, force, planned) if report is not None else None
        _make_outdir(out, outdir_path)
        fleet = _Fleet(found.store, out, outdir_path, options, force, pool, say, progress, on_result)
        with Manifest(out, outdir_path) as manifest:
            fleet.run(planned, manifest)
        summary = FleetSummary(fleet.in_order(planned), time.perf_counter() - started, pool.where, fleet.notes)
    finally:
        pool.close()
    summary.warnings = [*notes, *found.notes, *summary.warnings]
    if page is not None:
        from scanbatch.fleet.page import write_page

        write_page(page, summary, command or f"scanbatch.filter_recordings({texts!r}, {os.fspath(outdir)!r}, ...)")
    return summary


class _Fleet:
    """One run's state: what each recording became, the manifest kept up to date as outcomes come in."""

    def __init__(
        self,
        source: Store,
        out: Store,
        outdir: str,
        options: RecordingOptions,
        force: bool,
        pool: runner.Pool,
        say: Callable[[str], None],
        progress: Progress | None,
        on_result: Callable[[RecordingResult], None] | None,
    ) -> None:
        self.source, self.out, self.outdir = source, out, outdir
        self.options, self.job, self.force, self.pool = options, options.job_key(), force, pool
        self.say, self.progress, self.on_result = say, progress, on_result
        self.results: dict[str, RecordingResult] = {}
        self.notes: list[str] = []
        self.by_output: dict[str, Planned] = {}
        self.done = [0, 0, 0, 0]  # recordings done, to do, bytes done, to do

    def run(self, planned: list[Planned], manifest: Manifest) -> None:
        self.manifest = manifest
        present = _present(self.out, self.outdir)
        tasks = []
        for p in planned:
            task = self._decide(p, present(p.output))
            if task is not None:
                tasks.append(task)
        tasks.sort(key=lambda t: -t.size)  # the largest first: the last recordings of the run are small ones
        self.done = [0, len(tasks), 0, sum(t.size for t in tasks)]
        if self.progress is not None and tasks:
            self.progress(*self.done)
        try:
            runner.run(tasks, self.pool, self._outcome, self._note, self._start)
        except (KeyboardInterrupt, Interrupted) as err:
            stop = err if isinstance(err, Interrupted) else Interrupted()
            self._remove_temporaries(planned)
            kept = sum(r.status == FILTERED for r in self.results.values())
            raise Interrupted(
                stop.signum,
                f"{kept} recording{'s' if kept != 1 else ''} filtered before the interrupt, complete and kept "
                f"(no output is half-written); the same command goes on from there",
            ) from None

    def _remove_temporaries(self, planned: list[Planned]) -> None:
        """After an interrupt, once the workers are gone: the temporaries a worker could not remove itself (a
        second signal while it cleaned up) are those of a dead process with a free lock, beside the outputs."""
        if isinstance(self.out, RemoteStore):  # an object appears only complete: no temporaries there
            return
        from pathlib import Path

        from scanbatch.io import remove_stale_temporaries

        for folder in {self.out.parent(p.output) for p in planned}:
            remove_stale_temporaries(Path(folder))

    def _decide(self, p: Planned, now: str | None) -> Task | None:
        """Skip what is done; refuse, without --force, an output that the manifest does not know as this fleet's
        (one it knows is redone when stale, damaged or unfinished); give the rest out."""
        url, out_url = self.source.url(p.found.path), self.out.url(p.output)
        entry = self.manifest.lookup(p.relative)
        done = entry is not None and entry.done_from(url, identity(p.found), self.job) and entry.summary is not None
        if (
            done
            and entry is not None
            and entry.summary is not None
            and not self.force
            and now is not None
            and now == entry.output_id
        ):
            summary = adapter.summary_from_dict(entry.summary)
            code, error = verdict(summary, self.options.max_changed)
            warned = list(entry.warnings)
            self._result(RecordingResult(url, out_url, SKIPPED, code, error, warned, summary, p.found.size))
            return None
        if now is not None and not self.force and entry is None:  # not this fleet's output (its manifest says)
            error = f"{out_url} exists; use --force to replace it"
            self._result(RecordingResult(url, out_url, FAILED, EXIT_USAGE, error, input_bytes=p.found.size))
            return None
        self.by_output[out_url] = p
        return Task(url, p.found.folder, out_url, self.options, replace=now is not None, size=p.found.size)

    def _start(self, task: Task) -> None:
        p = self.by_output[task.output]
        self.manifest.started(p.relative, task.input, identity(p.found), self.job)

    def _outcome(self, task: Task, outcome: Outcome) -> None:
        p = self.by_output[task.output]
        summary = adapter.summary_from_dict(outcome.summary) if outcome.summary is not None else None
        if summary is not None and outcome.output_stamp is not None:
            made = (task.input, identity(p.found), self.job, outcome.output_stamp)
            warned = tuple(outcome.warnings)
            self.manifest.done(Entry(p.relative, "done", *made, outcome.exit_code, outcome.summary, warned))
        status = FILTERED if summary is not None else FAILED
        result = RecordingResult(task.input, task.output, status, outcome.exit_code, outcome.error)
        result.warnings, result.summary, result.input_bytes = outcome.warnings, summary, task.size
        result.seconds, result.worker, result.peak_rss = outcome.seconds, outcome.worker, outcome.peak_rss
        self._result(result)
        self.done[0] += 1
        self.done[2] += task.size
        if self.progress is not None:
            self.progress(*self.done)

    def _result(self, result: RecordingResult) -> None:
        self.results[result.output] = result
        for note in result.warnings:
            self.say(note)
        if self.on_result is not None:
            self.on_result(result)

    def _note(self, note: str) -> None:
        self.notes.append(note)
        self.say(note)

    def in_order(self, planned: list[Planned]) -> list[RecordingResult]:
        return [self.results[url] for p in planned if (url := self.out.url(p.output)) in self.results]


def _present(out: Store, outdir: str) -> Callable[[str], str | None]:
    """What is at each output now (its fingerprint, None: nothing): object storage listed once, files looked at."""
    if not isinstance(out, RemoteStore):
        return lambda path: fingerprint(out, path)
    from scanbatch.fleet.discovery import folder_identity

    listing = out.files(outdir) if out.kind(outdir) == "dir" else []
    files = {e.path: e for e in listing}
    below: dict[str, list[Any]] = {}
    for entry in listing:
        below.setdefault(out.parent(entry.path), []).append(entry)

    def at(path: str) -> str | None:
        if path in files:
            return identity(files[path])
        return folder_identity(out, path, below[path]) if path in below else None

    return at


def _make_outdir(out: Store, outdir: str) -> None:
    """Create a local OUTDIR (and the folders above it); an object store has none to make, but its bucket must
    exist (checked when the manifest is opened)."""
    if isinstance(out, RemoteStore):
        return
    if out.kind(outdir) == "file":
        raise ScanbatchError(f"OUTDIR {outdir} is a file; give a folder (several INPUTs go into one)")
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as err:
        raise ScanbatchError(f"OUTDIR {outdir}: cannot create it ({err.strerror or err})") from None


def _check_report(report: str | os.PathLike[str], force: bool, planned: list[Planned]) -> Any:
    from scanbatch.fleet.page import check_page

    return check_page(os.fspath(report), force, [p.found.path for p in planned])


def _clouds(cloud_topic: str | Mapping[str | None, str] | None) -> tuple[tuple[str | None, str], ...]:
    if isinstance(cloud_topic, Mapping):
        return tuple(cloud_topic.items())
    return ((None, cloud_topic),) if cloud_topic else ()


def _python_warning(note: str) -> None:
    warnings.warn(note, UserWarning, stacklevel=3)
