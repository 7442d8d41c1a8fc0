"""``scanbatch plot``: pick one scan, trace it through the chain (or against its filtered twin), draw, save."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import ChainConfig
from scanbatch.codec import CodecError, layout_of
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import (
    STDIO,
    Connection,
    Destination,
    check_output,
    detect_input,
    input_guards,
    open_reader,
    reads_once,
)
from scanbatch.job.batching import Batcher, decode_batch
from scanbatch.job.tf_stage import tf_feed
from scanbatch.plot.shapes import Shape, chain_shapes
from scanbatch.plot.source import (
    NS,
    Picked,
    ScanPicker,
    TopicMessages,
    as_arrays,
    decode_one,
    default_scan_topic,
    pair_counts,
)
from scanbatch.plot.timeline import Timeline
from scanbatch.plot.trace import NONE, ScanTrace, trace_chain, trace_pair
from scanbatch.scan import ScanBatch

if TYPE_CHECKING:
    from scanbatch.tf.feed import TfFeed

SUFFIXES = (".png", ".svg")
TF_WAIT_NS = NS  # transforms read past the scan, as laser_filters' waitForTransform waits up to 1 s
_NEAR = 512  # filtered scans kept while looking for the picked raw scan's twin


@dataclass
class PlotRequest:
    input: str
    output: str
    topic: str | None = None  # None: the recording's only LaserScan topic, else /scan (set once read)
    chain: ChainConfig | None = None
    disabled: tuple[str, ...] = ()
    compat: str | None = None
    filtered_topic: str | None = None  # without a chain: the output to compare with (default TOPIC_filtered)
    at: float | None = None
    index: int | None = None
    timeline: bool = False
    force: bool = False  # replace existing figures
    chains: ChainSet | None = field(init=False, default=None)  # ``chain``, built and checked once

    def __post_init__(self) -> None:
        if self.chain is not None:
            self.chains = ChainSet({None: self.chain}, self.disabled, self.compat)


@dataclass
class PlotResult:
    picked: Picked
    trace: ScanTrace
    shapes: list[Shape]
    timeline: Timeline | None = None
    topic: str = ""
    written: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Any] = field(default_factory=list)  # the matplotlib Figures saved (scan, then timeline)


def result_lines(result: PlotResult) -> list[str]:
    """What the plot shows, as text: the scan, per filter what it did to it, the files written."""
    picked, trace = result.picked, result.trace
    lines = [
        f"{result.topic}: scan {picked.number} at {picked.seconds:.3f} s: {picked.scan.beams} beams, "
        f"{int(trace.raw_points.sum())} raw points, {int(trace.final_points.sum())} filtered"
    ]
    for stage, (name, kind) in enumerate(zip(trace.names, trace.types)):
        changed = trace.counts[stage] if stage < len(trace.counts) else 0
        lines.append(f"  {name} [{kind}]: changed {changed} beams: {', '.join(stage_words(trace, stage))}")
    lines += [f"  note: {note}" for note in result.notes + [s.note for s in result.shapes if s.note]]
    lines += [f"wrote {path}" for path in result.written]
    return lines


def stage_words(trace: ScanTrace, stage: int) -> list[str]:
    """What one filter did to the points of the scan, in words that stay true when a later filter undid it:
    points it removed for good, output points it moved or gave a new intensity (the first filter that changed
    them), points it removed that a later filter filled in again, and points it filled in itself."""
    final = trace.final_points
    first = final & (trace.changed_by == stage)
    refilled = first & (trace.filled_by != NONE) & (trace.filled_by != stage)
    kept = first & (trace.filled_by == NONE)  # a point the filter filled in itself counts as filled in
    moved = kept & _range_changed(trace)
    words = [f"removed {int((trace.removed & (trace.removed_by == stage)).sum())} points"]
    if moved.any():
        words.append(f"moved {int(moved.sum())}")
    if (kept & ~moved).any():
        words.append(f"gave {int((kept & ~moved).sum())} a new intensity")
    for filler in sorted(set(trace.filled_by[refilled].tolist())):
        count = int((refilled & (trace.filled_by == filler)).sum())
        words.append(f"removed {count} that {trace.names[filler]} filled in again")
    words.append(f"filled in {int((final & (trace.filled_by == stage)).sum())}")
    if trace.failed_by == stage:
        words.append("failed the scan")
    return words


def _range_changed(trace: ScanTrace) -> np.ndarray:
    """Raw beam i is in the output with another range (bit for bit) than it came in with."""
    out = np.zeros(trace.raw.beams, bool)
    if trace.final is None:
        return out
    mapped = np.flatnonzero(trace.final_beam >= 0)
    raw = trace.raw.ranges[0, mapped].astype(np.float32).view(np.uint32)
    final = trace.final.ranges[0, trace.final_beam[mapped]].astype(np.float32).view(np.uint32)
    out[mapped] = raw != final
    return out


def timeline_path(output: str) -> str:
    path = Path(output)
    return str(path.with_name(f"{path.stem}_timeline{path.suffix}"))


def check_figures(request: PlotRequest) -> list[Destination]:
    """Where the figures go, checked as OUTPUT is (never an input, never through a symbolic link, an existing
    file replaced only with --force): -o FILE, and with --timeline FILE_timeline beside it."""
    output = request.output
    suffix = Path(output).suffix.lower()
    if suffix not in SUFFIXES:
        raise ScanbatchError(f"-o {output}: write a .png or .svg file")
    if not Path(output).parent.is_dir():
        raise ScanbatchError(f"-o {output}: no such directory {Path(output).parent}")
    if request.timeline and reads_once(request.input):
        raise ScanbatchError(f"--timeline reads INPUT a second time: give a file, not {request.input}")
    chains = [request.chain.source] if request.chain is not None and Path(request.chain.source).is_file() else []
    guards = input_guards(request.input, detect_input(request.input)[1], chains, request.input == STDIO)
    figures = [check_output(output, guards, request.force, "-o")]
    if request.timeline:
        figures.append(check_output(timeline_path(output), [*guards, figures[0].guard()], request.force, "-o"))
    return figures


def run_plot(request: PlotRequest) -> PlotResult:
    """Everything ``scanbatch plot`` does; returns what was drawn and the files written."""
    from scanbatch.plot import require_matplotlib

    require_matplotlib()
    figures = check_figures(request)
    if request.chain is not None:
        result = _with_chain(request)
        title = f"{request.topic} through {Path(request.chain.source).name}"
    else:
        result = _with_output(request)
        title = f"{request.topic} against {_filtered_topic(request)}"
    result.topic = _topic(request)
    from scanbatch.plot.figures import figure_bytes, scan_figure, timeline_figure
    from scanbatch.report.files import write_file

    result.figures.append(scan_figure(result.trace, _scan_title(request, result), result.shapes, result.notes))
    if request.timeline:
        result.timeline = _chain_timeline(request) if request.chain is not None else _pair_timeline(request)
        mark = result.picked.seconds if result.timeline.by_stamp else float(result.picked.number)
        result.figures.append(timeline_figure(result.timeline, title, mark))
    for figure, destination in zip(result.figures, figures, strict=True):
        write_file(destination, figure_bytes(figure, Path(destination.path).suffix.lower()[1:]))
        result.written.append(destination.path)
    return result


def _scan_title(request: PlotRequest, result: PlotResult) -> str:
    picked, trace = result.picked, result.trace
    scan = picked.scan
    source = Path(request.chain.source).name if request.chain else _filtered_topic(request)
    kept = int(trace.final_points.sum())
    return (
        f"{request.topic}, scan {picked.number} at {picked.seconds:.3f} s "
        f"(stamp {int(scan.stamp_sec[0])}.{int(scan.stamp_nsec[0]):09d}), {scan.beams} beams\n"
        f"{source}: {kept} of {int(trace.raw_points.sum())} points kept"
    )


# -- with a chain: run it on the picked scan -------------------------------------------------------


def _with_chain(request: PlotRequest) -> PlotResult:
    assert request.chains is not None
    chain = request.chains.take(request.topic or "")  # the one chain, for whichever topic is plotted
    feed: TfFeed | None = tf_feed() if chain.tf_frames() else None  # the recording's transforms, read as they pass
    context = FilterContext(tf=feed.buffer if feed is not None else None)
    history = _History(chain, context) if chain.stateful else None
    with open_reader(request.input) as reader:
        messages = TopicMessages(
            reader, lambda c: c.topic == request.topic or (feed is not None and c.is_tf), _topic_chooser(request)
        )
        if feed is not None:
            messages.on_connection = feed.watch
        picker = ScanPicker(request.index, request.at)
        until: int | None = None
        for message in messages:
            if until is not None and message.log_time > until:
                break
            if feed is not None and feed.add(message):
                continue
            if until is not None or message.connection.topic != request.topic:
                continue
            scan = decode_one(message)
            if scan is None:
                continue
            before = picker.offer(message, scan)
            if history is not None:
                history.add(before)
            if picker.picked is not None:
                if feed is None:
                    break
                until = picker.picked.message.log_time + TF_WAIT_NS
        if picker.picked is None:
            messages.check_scan_topic(_topic(request))
        picked = picker.finish(_topic(request))
    notes = []
    if history is not None:
        history.flush()
        notes.append(f"stateful chain: the {picked.number} scans before this one were filtered first")
    trace = trace_chain(chain, picked.scan, context)
    frame = str(picked.scan.frame_id[0])
    shapes = chain_shapes(chain, frame, int(picked.scan.stamps_ns[0]), context.tf)
    return PlotResult(picked, trace, shapes, notes=notes)


def _topic_chooser(request: PlotRequest, outputs: bool = False) -> Any:
    """Without --topic: set ``request.topic`` from the recording's connections, once they are known."""
    if request.topic is not None:
        return None

    def choose(seen: dict[str, Connection]) -> None:
        request.topic = default_scan_topic(seen, outputs, request.filtered_topic)

    return choose


def _filtered_topic(request: PlotRequest) -> str:
    return request.filtered_topic or f"{request.topic}_filtered"


class _History:
    """The scans before the picked one, through a stateful chain in batches (their outputs are dropped)."""

    def __init__(self, chain: FilterChain, context: FilterContext) -> None:
        self.chain, self.context = chain, context
        self.batcher = Batcher(256, chain.widest)

    def add(self, scans: Iterable[Picked]) -> None:
        for picked in scans:
            message = picked.message
            try:
                layout = layout_of(message.data, message.connection.encoding)
            except CodecError:
                continue  # (decode_one took it, so this does not happen)
            for batch in self.batcher.add(message, layout):
                self.chain.runs(decode_batch(batch), self.context)

    def flush(self) -> None:
        if batch := self.batcher.take():
            self.chain.runs(decode_batch(batch), self.context)


def _chain_timeline(request: PlotRequest) -> Timeline:
    """The chain over the whole topic, read as batches, with what each filter did to each scan recorded. Frame-aware
    filters look up the recording's transforms, all of them (where ``filter`` waits --tf-wait for each scan's)."""
    from scanbatch.api.recording import Recording

    assert request.chains is not None
    chain = request.chains.replica(_topic(request))  # a chain of its own: the whole topic, from its first scan
    recorder = chain.record()
    with Recording(request.input) as recording:
        context = FilterContext(tf=recording.transforms() if chain.tf_frames() else None)
        for batch in recording.scans(_topic(request)):
            chain.runs(batch, context)
    return Timeline.from_recorder(_topic(request), recorder)


def _topic(request: PlotRequest) -> str:
    assert request.topic is not None  # chosen once the recording's connections are known
    return request.topic


# -- without a chain: the recording's raw topic against its filtered topic ------------------------------


def _with_output(request: PlotRequest) -> PlotResult:
    with open_reader(request.input) as reader:
        messages = TopicMessages(
            reader, lambda c: c.topic in (request.topic, _filtered_topic(request)), _topic_chooser(request, True)
        )
        picker = ScanPicker(request.index, request.at)
        near: dict[tuple[str, int], ScanBatch] = {}  # recent filtered scans by log time and by stamp
        twin: ScanBatch | None = None
        for message in messages:
            scan = decode_one(message)
            if scan is None:
                continue
            if message.connection.topic == _filtered_topic(request):
                keys = (("log", message.log_time), ("stamp", int(scan.stamps_ns[0])))
                if picker.picked is not None:
                    if keys[0] == _log_key(picker.picked) or keys[1] == _stamp_key(picker.picked):
                        twin = scan
                        break
                    continue
                for key in keys:
                    near[key] = scan
                while len(near) > 2 * _NEAR:
                    del near[next(iter(near))]
            elif picker.picked is None:
                picker.offer(message, scan)
                if picker.picked is not None:
                    twin = near.get(_log_key(picker.picked), near.get(_stamp_key(picker.picked)))
                    if twin is not None:
                        break
        if picker.picked is None or twin is None:
            messages.check_scan_topic(_topic(request))
        filtered_topic = _filtered_topic(request)
        if twin is None and filtered_topic not in messages.seen:
            raise ScanbatchError(
                f"topic {filtered_topic} is not in the recording: give --chain to run a chain, "
                "or --filtered-topic for the filtered scans' topic"
            )
        picked = picker.finish(_topic(request))
    trace = trace_pair(picked.scan, twin, chain_label(filtered_topic), "output")
    notes = [] if twin is not None else [f"no scan on {filtered_topic} has its log time or stamp: the chain dropped it"]
    return PlotResult(picked, trace, [], notes=notes)


def _log_key(picked: Picked) -> tuple[str, int]:
    return "log", picked.message.log_time


def _stamp_key(picked: Picked) -> tuple[str, int]:
    return "stamp", int(picked.scan.stamps_ns[0])


def _pair_timeline(request: PlotRequest) -> Timeline:
    filtered_topic = _filtered_topic(request)
    with open_reader(request.input) as reader:
        messages = TopicMessages(reader, lambda c: c.topic in (request.topic, filtered_topic))
        counts = pair_counts(iter(messages), _topic(request), filtered_topic)
    stamps, beams, changed, dropped = as_arrays(counts)
    failed_by = dropped.astype("int16") - 1  # 0 (the chain) where dropped, NOT_FAILED elsewhere
    return Timeline(_topic(request), [chain_label(filtered_topic)], stamps, beams, changed, failed_by)


def chain_label(filtered_topic: str) -> str:
    """The legend name of a recorded chain's work: what tells the raw topic from ``filtered_topic``."""
    return f"the chain ({filtered_topic})"
