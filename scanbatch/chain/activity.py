"""Which scans each filter of a chain sees, and with which parameters: its windows and condition evaluated by the
scans' log times, a vectorised mask per batch, and the recorded parameter changes due by then.

``Timeline`` holds what a ``when`` condition said over the recording (its test's result for each message of its
topic, by log time); ``ParamQueue`` the reconfigure calls recorded for one filter (scanbatch.chain.replay fills
it). ``Activity`` is one chain's view of them: ``masks`` says, once per batch, which scans each filter is on for;
``segments`` cuts a run of scans where a filter turns on or off (and, while it is on, where a recorded change
falls); ``reconfigure`` hands the filter the changes due before a run. The result is the same however the scans
are batched: a run ends exactly where a window, the condition or a parameter changes.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanbatch.chain.messages import FieldReader
from scanbatch.chain.switches import Condition, Switch, Test
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import ScanFilter

Segment = tuple[int, int, bool]  # rows [start, end) of a batch, and whether the filter is on for them


class Timeline:
    """A condition's truth over log time: the test's result for each message of its topic, the latest at or
    before a time deciding (a later one in the recording wins a tie); false before the first message.

    Only changes are kept (one entry per switch of the result), so a topic at any rate costs a few bytes.
    """

    def __init__(self) -> None:
        self._times: list[int] = []
        self._truth: list[bool] = []
        self._arrays: tuple[np.ndarray, np.ndarray] | None = None
        self.messages = 0
        self.last_ns: int | None = None  # the latest log time added

    def add(self, log_time: int, truth: bool) -> None:
        self.messages += 1
        if self.last_ns is None or log_time >= self.last_ns:
            self.last_ns = log_time
            if self._truth and self._truth[-1] == truth:
                return  # no change
            self._times.append(log_time)
            self._truth.append(truth)
        else:  # out of log-time order: into its place (after any of the same time)
            at = bisect.bisect_right(self._times, log_time)
            self._times.insert(at, log_time)
            self._truth.insert(at, truth)
        self._arrays = None

    def at(self, log_times: np.ndarray) -> np.ndarray:
        """(n,) bool: the condition at each of ``log_times``."""
        if self._arrays is None:
            self._arrays = (np.array(self._times, np.int64), np.array([False, *self._truth], bool))
        times, truth = self._arrays
        return truth[np.searchsorted(times, log_times, side="right")]

    def spans(self, end_ns: int) -> list[tuple[int, int]]:
        """The [start, end) log-time spans where the condition held, up to ``end_ns``."""
        out = []
        start = None
        for time, truth in zip(self._times, self._truth, strict=True):
            if truth and start is None:
                start = time
            elif not truth and start is not None:
                out.append((start, time))
                start = None
        if start is not None and start < end_ns:
            out.append((start, end_ns))
        return out


def predicate(test: Test, reader: FieldReader, where: str) -> Callable[[Any], bool]:
    """The test as a function of the field's value, checked once against the field's kind (bool, int, float,
    string): ``equals: true`` on a number, or ``above`` on a string, is a ScanbatchError. A float32 field is
    compared in float32 (``equals: 0.1`` matches the float32 0.1 a robot published)."""
    kind = reader.kind
    if test.kind == "range":
        if kind not in ("int", "float"):
            raise ScanbatchError(f"{where}: above and below compare numbers, and the field is a {kind}")
        lo = -np.inf if test.above is None else test.above
        hi = np.inf if test.below is None else test.below
        return lambda value: bool(lo < value < hi)
    for value in test.values:
        if not _fits(value, kind):
            raise ScanbatchError(f"{where}: {value!r} cannot equal the field, a {kind}")
    if kind == "float" and reader.float32:
        wanted32 = {float(np.float32(v)) for v in test.values}
        return lambda value: float(np.float32(value)) in wanted32
    wanted = set(test.values)  # of the field's kind (checked above): True never stands for 1 here
    return lambda value: value in wanted


def _fits(value: Any, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "string":
        return isinstance(value, str)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass(frozen=True)
class ParamCall:
    """One recorded reconfigure call for a filter: the values its C++ callback received (Noetic: the whole
    config; ROS 2: the parameters set) and, of them, those that changed (what the summary lists)."""

    log_time: int
    values: Mapping[str, Any]
    changed: Mapping[str, Any]


class ParamQueue:
    """The reconfigure calls recorded for one filter of one node, in log-time order (appended as the recording
    is read; each chain that follows them keeps its own place)."""

    def __init__(self) -> None:
        self.calls: list[ParamCall] = []
        self.times: list[int] = []
        self.startup: dict[str, Any] | None = None  # the values the node started with (never applied)
        self.startup_ns: int | None = None

    def add(self, call: ParamCall) -> None:
        at = bisect.bisect_right(self.times, call.log_time)  # at the end, unless out of log-time order
        self.times.insert(at, call.log_time)
        self.calls.insert(at, call)


@dataclass
class AppliedChange:
    """A recorded parameter change as the chain took it (``--json``: per filter)."""

    time_ns: int  # its log time
    parameter: str
    value: Any
    applied: bool = True
    why: str = ""  # why it was not applied


@dataclass
class _Stage:
    name: str
    edges: np.ndarray | None  # merged window bounds [lo0, hi0, lo1, hi1, ...] in log-time ns; None: any time
    timeline: Timeline | None
    queue: ParamQueue | None
    filt: ScanFilter
    next_call: int = 0
    changes: list[AppliedChange] = field(default_factory=list)
    scans_inactive: int = 0


class Activity:
    """One chain's windows, conditions and recorded parameter changes, per enabled filter (stage).

    ``origin_ns`` is the log time of the recording's first message (windows given in seconds after it).
    ``timelines`` gives each condition's Timeline; ``queues`` (stage -> ParamQueue) the recorded parameter
    changes of the filters that follow them.
    """

    def __init__(
        self,
        names: Sequence[str],
        switches: Sequence[Switch | None],
        filters: Sequence[ScanFilter],
        origin_ns: int,
        timelines: Mapping[Condition, Timeline] | None = None,
        queues: Mapping[int, ParamQueue] | None = None,
    ) -> None:
        timelines = timelines or {}
        queues = queues or {}
        self.origin_ns = origin_ns
        self.stages: list[_Stage] = []
        self._initial = [filt.params for filt in filters]  # as the chain file gives them
        for k, (name, switch, filt) in enumerate(zip(names, switches, filters, strict=True)):
            edges = timeline = None
            if switch is not None and switch.windows is not None:
                edges = _edges([w.span(origin_ns) for w in switch.windows])
            if switch is not None and switch.condition is not None:
                if switch.condition not in timelines:
                    raise ScanbatchError(f"{switch.condition.where}: no timeline for {switch.condition.topic}")
                timeline = timelines[switch.condition]
            self.stages.append(_Stage(name, edges, timeline, queues.get(k), filt))

    def mask(self, stage: int, log_times: np.ndarray) -> np.ndarray | None:
        """(n,) bool: whether the filter is on at each of ``log_times``; None when it is on throughout."""
        s = self.stages[stage]
        on = None
        if s.edges is not None:
            on = (np.searchsorted(s.edges, log_times, side="right") & 1).astype(bool)
        if s.timeline is not None:
            held = s.timeline.at(log_times)
            on = held if on is None else on & held
        return on

    def masks(self, log_times: np.ndarray) -> list[np.ndarray | None]:
        """Per stage, ``mask`` for a batch's log times, once per batch; None where the filter is on for all."""
        out: list[np.ndarray | None] = []
        for k in range(len(self.stages)):
            on = self.mask(k, log_times)
            out.append(None if on is None or on.all() else on)
        return out

    def due(self, stage: int) -> bool:
        """Whether a recorded parameter change for the filter is still to be handed to it."""
        s = self.stages[stage]
        return s.queue is not None and s.next_call < len(s.queue.times)

    def segments(self, stage: int, on: np.ndarray | None, log_times: np.ndarray | None = None) -> list[Segment]:
        """Consecutive runs of rows where the filter is on (``on``: per row, None: on for all) or off, cut also,
        while it is on, where a recorded parameter change falls (give ``log_times`` when one is ``due``): a change
        applies from the first scan that reaches its log time."""
        if on is None:
            n = len(log_times) if log_times is not None else 0
            segments = [(0, n, True)]
        else:
            n = len(on)
            cuts = (np.flatnonzero(on[1:] != on[:-1]) + 1).tolist()
            bounds = [0, *cuts, n]
            states = on[[0, *cuts]].tolist()
            segments = [(a, b, bool(state)) for a, b, state in zip(bounds, bounds[1:], states)]
        s = self.stages[stage]
        if log_times is not None and s.queue is not None and s.next_call < len(s.queue.times):
            reached = np.maximum.accumulate(log_times)
            due = np.searchsorted(reached, np.array(s.queue.times[s.next_call :], np.int64), side="left")
            cuts_at = sorted(set(due.tolist()) - {0, n})
            if cuts_at:
                segments = [piece for segment in segments for piece in _cut(segment, cuts_at)]
        return segments

    def reconfigure(self, stage: int, until_ns: int) -> None:
        """Hand the filter every recorded change logged at or before ``until_ns`` not handed yet, in order."""
        s = self.stages[stage]
        if s.queue is None:
            return
        while s.next_call < len(s.queue.calls) and s.queue.times[s.next_call] <= until_ns:
            self._apply(s, s.queue.calls[s.next_call])
            s.next_call += 1

    def finish(self) -> None:
        """The recording ended: the changes logged after the last scan were still made (summary)."""
        for k in range(len(self.stages)):
            self.reconfigure(k, np.iinfo(np.int64).max)

    def changes(self, stage: int) -> list[AppliedChange]:
        return self.stages[stage].changes

    def startup_notes(self) -> list[str]:
        """Where the start-up state recorded for a filter differs from the chain file (one line per filter)."""
        notes = []
        for s, initial in zip(self.stages, self._initial, strict=True):
            if s.queue is None or not s.queue.startup:
                continue
            fields = {f.name: f for f in dataclasses.fields(initial)}
            differ = []
            for name, recorded in s.queue.startup.items():
                if name not in fields:
                    continue
                ours = getattr(initial, name)
                convert = fields[name].metadata.get("convert")
                try:
                    theirs = convert(recorded) if callable(convert) else recorded
                except ValueError:
                    theirs = recorded
                if not same(ours, theirs):
                    differ.append(f"{name} {_text(recorded)} (the chain file: {_text(ours)})")
            if differ:
                at = (s.queue.startup_ns or self.origin_ns) - self.origin_ns
                notes.append(
                    f"--replay-params: {s.name}: the start-up config recorded at {at / 1e9:.3f} s differs from the "
                    f"chain file: {', '.join(differ)}; the chain file's values hold until a recorded change"
                )
        return notes

    def _apply(self, s: _Stage, call: ParamCall) -> None:
        refused = s.filt.reconfigure(call.values)
        for name, value in call.changed.items():
            why = refused.get(name, "")
            s.changes.append(AppliedChange(call.log_time, name, _plain(value), not why, why))


def _edges(spans: list[tuple[int, int]]) -> np.ndarray:
    """Windows [lo, hi) merged where they overlap or touch, as a flat sorted array of bounds."""
    merged: list[list[int]] = []
    for lo, hi in sorted(spans):
        if hi <= lo:
            continue
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return np.array([bound for span in merged for bound in span], np.int64)


def _cut(segment: Segment, cuts: list[int]) -> list[Segment]:
    a, b, on = segment
    if not on:
        return [segment]
    inside = [c for c in cuts if a < c < b]
    bounds = [a, *inside, b]
    return [(x, y, True) for x, y in itertools.pairwise(bounds)]


def same(a: Any, b: Any) -> bool:
    """Equal parameter values: NaN equals NaN, 1 equals 1.0, True never equals 1; sequences item by item."""
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return bool(a == b)


def _text(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _plain(value: Any) -> Any:
    """A recorded value as JSON takes it (numpy scalars as Python ones)."""
    return value.item() if isinstance(value, np.generic) else value
