"""``filter_recording``: what ``scanbatch filter`` does, as a function.

Every check comes before any output exists (the chains, the options, where the output may go); the output is
written beside its place and renamed into it once whole (or streamed into stdout, a device or a FIFO); the reader
and the writer are closed however the run ends; what could not be read or copied is in the summary it returns.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from scanbatch.api.chain import ActiveWindows, ChainsSource, chain_set
from scanbatch.api.output_choice import OutputChoice, choose_output
from scanbatch.chain.chain_set import ChainSet
from scanbatch.errors import Interrupted, ScanbatchError
from scanbatch.filters.notes import ChainWarning
from scanbatch.io import (
    DEFAULT_MAX_CHUNK,
    STDIO,
    STREAMING,
    Destination,
    Reader,
    atomic_output,
    check_output,
    check_stdout,
    detect_input,
    family_of,
    input_guards,
    open_reader,
    open_stream_reader,
    open_writer,
    stdout_guard,
)
from scanbatch.job import DEFAULT_BATCH_SIZE, CutOptions, FilterOptions, JobResult, RunSummary, TfOptions, run_job
from scanbatch.job.tf_stage import static_record

Progress = Callable[[int, "int | None"], None]  # (messages read, messages in the recording when it says)
StaticTransform = tuple[str, str, float, float, float, float, float, float]  # parent child x y z yaw pitch roll


def filter_recording(
    input: str | os.PathLike[str],
    output: str | os.PathLike[str],
    chain: ChainsSource,
    *,
    node: str | Mapping[str | None, str] | None = None,
    flavour: str | None = None,
    disable: Collection[str] = (),
    active: ActiveWindows | None = None,
    replay_params: bool = False,
    topics: Collection[str] = (),
    output_topics: Mapping[str, str] | None = None,
    replace: bool = False,
    format: str | None = None,
    storage: str | None = None,
    compression: str | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    max_chunk_size: int = DEFAULT_MAX_CHUNK,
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
    report: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    on_warning: Callable[[str], None] | None = None,
    command: str | None = None,
    opened: BinaryIO | None = None,
) -> RunSummary:
    """Filter the scans of ``input`` and write ``output``: every original message plus the filtered scans.

    The keyword options are ``scanbatch filter``'s (README, "Commands"): ``chain`` as ``--chain`` (a file, YAML
    text, a Chain, or a mapping of topic, None for the others, to one of those), ``flavour`` as ``--compat``,
    ``disable`` as ``--disable``, ``active`` as ``--active`` (filter name -> ``"FROM:TO"`` or a list of them),
    ``replay_params`` as ``--replay-params`` (the recorded changes of ``node``'s parameters),
    ``format``/``storage``/``compression`` for the output, ``report`` as ``--report``;
    ``start``/``end`` as ``--start``/``--end`` (a number is seconds, as on the command line: after the first
    message, or Unix time from 1e9 on), ``include_topics``/``exclude_topics`` as ``--include-topic-regex`` /
    ``--exclude-topic-regex``, ``encoding`` and ``skip_unconvertible`` as ``--encoding``/``--skip-unconvertible``.
    Chain warnings (and what a report had to leave out, and what switching filters read around: ``summary.notes``)
    go to ``on_warning``, else to Python's warnings as ChainWarning; with ``strict`` a chain warning or any damage
    in ``input`` is an error instead. ``progress`` is called now and then with the messages read so far and the
    recording's count when it tells one.
    ``opened``: the input's bytes, an MCAP file already open for reading with seeks (an object in object storage,
    ``fsspec.open(url, "rb")``, read in ranges); ``input`` then only names it.

    Returns the run summary; ``summary.data_lost`` says whether part of the input could not be read (the
    command line's exit code 1). Raises ScanbatchError (see scanbatch.errors for its kinds) for anything the
    caller can mend, before any output exists; an interrupt leaves no half-written output.
    """
    input_path, output_path = os.fspath(input), os.fspath(output)
    chains = chain_set(chain, node, flavour, disable, active)
    _say_warnings(chains.warnings, strict, on_warning)
    if replace and output_topics:
        raise ScanbatchError("--replace and --output-topic exclude each other")
    options = FilterOptions(
        chains,
        tuple(topics),
        dict(output_topics or {}),
        replace,
        batch_size,
        record=report is not None,
        tf=tf_options(tf_topics, tf_static_topics, static_transforms, tf_wait, cloud_topic, cloud_frame),
        replay_nodes=replay_nodes(chains, node) if replay_params else None,
    )
    plan = plan_outputs(input_path, output_path, chains, format, storage, compression, force, report, opened)
    family = plan.choice.family
    options.cut = cut_options(start, end, include_topics, exclude_topics, family, encoding, skip_unconvertible)
    try:
        if opened is None:
            reader = open_reader(input_path, strict, max_chunk_size)
        else:
            reader = open_stream_reader(opened, input_path, strict, max_chunk_size)
        try:
            result = _run(reader, plan, options, progress)
        finally:
            reader.close()
        for note in result.summary.notes:  # switching filters: what was read around, changes not applied
            _warn(note, on_warning)
        if plan.report is not None:
            from scanbatch.report.page import write_report

            for note in write_report(plan.report, result, chains, command or _python_command(input_path)):
                _warn(f"--report {plan.report.path}: {note}", on_warning)
    except (KeyboardInterrupt, Interrupted) as err:
        kept = tuple(d.label for d in (plan.output, plan.report) if d is not None and d.complete)
        if not kept:
            raise
        stop = err if isinstance(err, Interrupted) else Interrupted()
        raise Interrupted(stop.signum, stop.detail, kept) from None
    return result.summary


@dataclass
class OutputPlan:
    """Where a run writes, checked: OUTPUT (None: stdout), what it will be, and the report page."""

    path: str
    output: Destination | None
    choice: OutputChoice
    report: Destination | None = None


def plan_outputs(
    input_path: str,
    output_path: str,
    chains: ChainSet,
    format: str | None,
    storage: str | None,
    compression: str | None,
    force: bool,
    report: str | os.PathLike[str] | None,
    opened: BinaryIO | None = None,
) -> OutputPlan:
    """Check every output before the run: never an input (the recording, a chain file), an existing one only with
    ``force``; the output's format from its name and the options. (An ``opened`` input is no local file.)"""
    chain_files = [source for source in chains.sources if Path(source).is_file()]
    recording = detect_input(input_path)[1] if opened is None else Path(input_path)
    guards = input_guards(input_path, recording, chain_files, opened is None and input_path == STDIO)
    destination = None if output_path == STDIO else check_output(output_path, guards, force)
    if destination is None:
        check_stdout(guards)
    stream = destination is not None and destination.stream
    choice = choose_output(output_path, format, storage, compression, stream=stream)
    if stream and not family_of(choice.family).streams:
        only = STREAMING
        raise ScanbatchError(f"{output_path}: a device or pipe takes only {only.label} (--format {only.name})")
    plan = OutputPlan(output_path, destination, choice)
    if report is not None:
        from scanbatch.report.page import check_report

        report_path = os.fspath(report)
        check_report(report_path)
        beside = destination.guard() if destination is not None else stdout_guard()
        plan.report = check_output(report_path, [*guards, beside], force, "--report")
    return plan


def replay_nodes(chains: ChainSet, node: str | Mapping[str | None, str] | None) -> dict[str | None, str]:
    """--replay-params: per chain, the node whose recorded changes apply (the node its file names, else ``node``
    for its topic or for all, else scan_to_scan_filter_chain)."""
    from scanbatch.chain.replay import replay_node

    nodes: Mapping[str | None, str] = node if isinstance(node, Mapping) else {} if node is None else {None: node}
    return {key: replay_node(config, nodes.get(key, nodes.get(None))) for key, config in chains.configs.items()}


def tf_options(
    tf_topics: Sequence[str] = (),
    tf_static_topics: Sequence[str] = (),
    static_transforms: Sequence[StaticTransform] = (),
    tf_wait: float = 1.0,
    cloud_topic: str | Mapping[str | None, str] | None = None,
    cloud_frame: str | None = None,
) -> TfOptions:
    """The transform and point-cloud options, checked (``cloud_topic``: one topic for every scan topic's clouds,
    or scan topic -> cloud topic, the key None for the others)."""
    clouds: dict[str | None, str] = {}
    if isinstance(cloud_topic, Mapping):
        clouds.update(cloud_topic)
    elif cloud_topic:
        clouds[None] = cloud_topic
    if clouds and not cloud_frame:
        raise ScanbatchError("--cloud-topic needs --cloud-frame FRAME, the frame the clouds are given in")
    if cloud_frame and not clouds:
        raise ScanbatchError("--cloud-frame needs --cloud-topic TOPIC, where the clouds go")
    return TfOptions(
        topics=tuple(tf_topics) or ("/tf",),
        static_topics=tuple(tf_static_topics) or ("/tf_static",),
        required=(*tf_topics, *tf_static_topics),
        static_transforms=tuple(static_record(*transform) for transform in static_transforms),
        wait_ns=wait_ns(tf_wait),
        cloud_topics=clouds,
        cloud_frame=cloud_frame or None,
    )


def cut_options(
    start: str | float | None,
    end: str | float | None,
    include_topics: Sequence[str],
    exclude_topics: Sequence[str],
    family: str,
    encoding: str | None = None,
    skip_unconvertible: bool = False,
) -> CutOptions:
    """--start/--end, the topic patterns and the output's encoding (a bag's, or MCAP's ``encoding``), checked (one
    line, exit 2, for a bad one); what a run does not ask for is not even loaded."""
    row = family_of(family)
    if encoding is not None and encoding not in ("ros1", "cdr"):
        raise ScanbatchError(f"--encoding {encoding}: give ros1 or cdr")
    if encoding is not None and row.encoding is not None and encoding != row.encoding:
        raise ScanbatchError(f"--encoding {encoding}: {row.title} holds {row.encoding} messages")
    if isinstance(include_topics, str) or isinstance(exclude_topics, str):
        raise ScanbatchError("include_topics/exclude_topics: give a list of regular expressions, not one string")
    time_range = topics = None
    if start is not None or end is not None:
        from scanbatch.selection.window import TimeRange

        time_range = TimeRange.parse(_time_text(start), _time_text(end))
    if include_topics or exclude_topics:
        from scanbatch.selection.topics import TopicSelection

        topics = TopicSelection.parse(tuple(include_topics), tuple(exclude_topics))
    return CutOptions(time_range, topics, encoding or row.encoding, skip_unconvertible)


def _time_text(value: str | float | None) -> str | None:
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScanbatchError(f"start/end {value!r}: give seconds (a number) or a time as --start takes it")
    return repr(value) if isinstance(value, float) else str(value)


def wait_ns(seconds: float) -> int:
    """--tf-wait in nanoseconds: ``inf`` (or any wait longer than a recording) waits until the end of the input."""
    if math.isnan(seconds) or seconds < 0:
        raise ScanbatchError(f"--tf-wait {seconds}: give a number of seconds (inf waits until the end of the input)")
    return min(round(seconds * 1e9) if math.isfinite(seconds) else 1 << 62, 1 << 62)


def _run(reader: Reader, plan: OutputPlan, options: FilterOptions, progress: Progress | None) -> JobResult:
    """The job into OUTPUT through a temporary beside it (or straight into stdout, a device or a pipe)."""
    total = reader.info.message_count
    tick = None if progress is None else lambda done: progress(done, total)
    choice, destination = plan.choice, plan.output
    source = reader.info
    if options.cut.encoding is not None:  # every message in one encoding: an MCAP header says its profile
        from scanbatch.convert import PROFILES

        source = dataclasses.replace(source, profile=PROFILES[options.cut.encoding])
    if destination is None or destination.stream:
        stream = None if destination is None else destination.open_stream()
        writer = open_writer(None, choice.family, source, choice.storage, stream, choice.compression)
        try:
            return run_job(reader, writer, options, plan.path, choice.family, tick)
        except (KeyboardInterrupt, Interrupted) as err:
            stop = err if isinstance(err, Interrupted) else Interrupted()
            sent = getattr(writer, "bytes_written", 0) / 1e6
            where = "on stdout" if destination is None else f"into {plan.path}"
            raise Interrupted(
                stop.signum,
                f"the MCAP stream {where} stops short after {sent:.1f} MB: whoever reads it has an incomplete "
                "recording (no summary or index; `mcap recover` can read what arrived)",
            ) from None
    with atomic_output(destination) as temporary:
        writer = open_writer(temporary, choice.family, source, choice.storage, compression=choice.compression)
        return run_job(reader, writer, options, plan.path, choice.family, tick)


def _say_warnings(notes: list[str], strict: bool, on_warning: Callable[[str], None] | None) -> None:
    """Each chain warning once, or with ``strict`` the first as an error."""
    if strict and notes:
        more = len(notes) - 1
        others = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{notes[0]} (refused: --strict{others})")
    for note in notes:
        _warn(note, on_warning)


def _warn(note: str, on_warning: Callable[[str], None] | None) -> None:
    if on_warning is not None:
        on_warning(note)
    else:
        warnings.warn(note, ChainWarning, stacklevel=3)


def _python_command(input_path: str) -> str:
    return f"scanbatch.filter_recording({input_path!r}, ...) (Python)"
