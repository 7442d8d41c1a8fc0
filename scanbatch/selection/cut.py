"""One run's choice of what its output holds of the input: --start/--end, the original topics, their conversion.

The job asks a ``Cut`` once per connection (``route``: are its originals written, and as which connection),
once per message (``where``: in the range, before it, after it) and once per chunk (``chunk_plan``: copied
whole, left unread, or read), and tells it what it left out; ``Cut.summary`` says all of it for the run's
summary. What the output holds besides the originals (filtered scans, clouds) and what frame-aware filters
read (transforms) is the job's, whatever the choice of originals: transforms are read from ``tf_lead_ns``
before --start (tf's cache time, so the first scans find theirs) until ``tf_lag_ns`` after --end (the longest a
scan waits for its transforms).
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Collection
from dataclasses import dataclass, field

from scanbatch.convert import Converter, MessageConversionError, Unconvertible, UnconvertibleError
from scanbatch.convert.messages import Convert
from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, RawMessage
from scanbatch.selection.latched import BeforeStart
from scanbatch.selection.times import describe
from scanbatch.selection.topics import EXCLUDE, INCLUDE, TopicSelection
from scanbatch.selection.window import EVERYTHING, TimeRange, Window

NS = 10**9
TF_LEAD_NS = 10 * NS  # tf's default cache time (scanbatch.tf.gate.CACHE_NS)
TF_LAG_NS = NS  # laser_filters' waitForTransform timeout (scanbatch.tf.gate.DEFAULT_WAIT_NS)


class Where(enum.Enum):
    BEFORE = "before --start"
    IN = "in the range"
    AFTER = "at or after --end"


class ChunkPlan(enum.Enum):
    COPY = "copy"  # wholly inside the range, every connection copied as it is: the chunk travels byte for byte
    SKIP = "skip"  # wholly outside the range and nothing in it is wanted: left unread
    READ = "read"  # message by message (an edge of the range, a topic left out or converted)


@dataclass(frozen=True)
class Route:
    """What becomes of one input connection's original messages."""

    copied: bool  # they go into the output
    like: Connection  # the connection the writer is given for them: the input's own, or its conversion
    convert: Convert | None = None  # re-serialises each message (None: copied byte for byte)
    why_not: str = ""  # why they are left out


@dataclass
class CutSummary:
    """What a cut left out and kept, for the run's summary (``--json``: ``selection``)."""

    start_ns: int | None = None  # the range [start, end) in nanoseconds since the epoch (None: open)
    end_ns: int | None = None
    first_ns: int | None = None  # the recording's first log time, which relative times count from
    left_out: dict[str, dict[str, object]] = field(default_factory=dict)  # topic -> {"why", "messages"}
    outside_range: int = 0  # original messages before --start or at/after --end, not kept
    kept_before_start: int = 0  # static transforms and latched messages from before --start
    converted_to: str = ""  # the encoding originals were converted to ('' when none was)
    notes: list[str] = field(default_factory=list)  # what a conversion could not carry; patterns matching nothing


class Cut:
    """The choice of one run; ``Cut()`` keeps every message of every topic as it is."""

    def __init__(
        self,
        time_range: TimeRange | None = None,
        topics: TopicSelection | None = None,
        *,
        static_topics: Collection[str] = ("/tf_static",),
        converter: Converter | None = None,
        skip_unconvertible: bool = False,
        tf_lead_ns: int = TF_LEAD_NS,
        tf_lag_ns: int = TF_LAG_NS,
    ) -> None:
        self.time_range = time_range or TimeRange()
        self.topics = topics or TopicSelection()
        self.converter = converter
        self.skip_unconvertible = skip_unconvertible
        self.tf_lead_ns = tf_lead_ns
        self.tf_lag_ns = tf_lag_ns
        self.before = BeforeStart(static_topics)
        self.window: Window | None = None if not self.time_range.whole else EVERYTHING
        self.routes: dict[int, Route] = {}
        self.problems: list[tuple[Connection, str]] = []  # connections that cannot be converted (not yet raised)
        self._left: Counter[str] = Counter()  # topic -> original messages left out (with the topic's route)
        self._why: dict[str, str] = {}
        self._lost: Counter[str] = Counter()  # topic -> messages that did not convert
        self._first: int | None = None
        self._last: int | None = None
        self._in_range = 0  # messages (and chunk messages) seen in the range
        self._outside = 0
        self._topics_seen: dict[str, None] = {}

    @property
    def trims(self) -> bool:
        return not self.time_range.whole

    # -- the range ----------------------------------------------------------------------------------------

    def begin(self, first_ns: int | None, last_ns: int | None) -> None:
        """Resolve the range against the recording's span as its index states it, and refuse a range that
        misses it (before any work); without an index the first message read resolves it (``where``)."""
        if self.window is not None and self.window is not EVERYTHING:
            return
        if first_ns is None:
            if not self.time_range.needs_first:
                self.window = self.time_range.window(None)
            return
        self._resolve(first_ns)
        self._first, self._last = first_ns, last_ns
        if last_ns is not None:
            self.time_range.check_overlap(self._window, first_ns, last_ns)

    def _resolve(self, first_ns: int) -> None:
        if self.window is None:
            self.window = self.time_range.window(first_ns)

    @property
    def _window(self) -> Window:
        assert self.window is not None, "the range is resolved by begin() or the first message"
        return self.window

    def where(self, log_time: int) -> Where:
        """Where a message logged at ``log_time`` lies (the first one resolves a range that needs it)."""
        self._first = log_time if self._first is None else min(self._first, log_time)
        self._last = log_time if self._last is None else max(self._last, log_time)
        if self.window is None:
            self._resolve(log_time)
        window = self._window
        if window.before(log_time):
            return Where.BEFORE
        if window.end is not None and log_time >= window.end:
            return Where.AFTER
        self._in_range += 1
        return Where.IN

    def feeds_tf(self, log_time: int) -> bool:
        """Whether a transform logged at ``log_time`` is read for frame-aware filters."""
        window = self._window
        if log_time < window.start - self.tf_lead_ns:
            return False
        return window.end is None or log_time < window.end + self.tf_lag_ns

    # -- connections --------------------------------------------------------------------------------------

    def route(self, connection: Connection) -> Route:
        """Decide once what becomes of a connection's originals (remembered for its messages)."""
        self._topics_seen.setdefault(connection.topic, None)
        self.before.watch(connection)
        route = self._decide(connection)
        self.routes[connection.id] = route
        if not route.copied:
            self._why.setdefault(connection.topic, route.why_not)
        return route

    def _decide(self, connection: Connection) -> Route:
        if not self.topics.keeps(connection.topic):
            option = INCLUDE if self.topics.include else EXCLUDE
            why = f"not matched by {option}" if self.topics.include else f"matched by {option}"
            return Route(False, connection, why_not=why)
        converter = self.converter
        if converter is None or not converter.needs(connection):
            return Route(True, connection)
        try:
            conversion = converter.plan(connection)
        except Unconvertible as problem:
            if not self.skip_unconvertible:
                self.problems.append((connection, str(problem)))
            return Route(False, connection, why_not=f"cannot be converted: {problem} (--skip-unconvertible)")
        return Route(True, conversion.connection, conversion.convert)

    def prepare(self, connections: Collection[Connection]) -> None:
        """The connections a recording lists up front, before they are routed (see Converter.prepare)."""
        if self.converter is not None:
            self.converter.prepare(connections)

    def check(self) -> None:
        """Refuse the run (one line naming every such topic) when a copied topic cannot be converted: called
        before the first message is written (at once, for a stream that defines a connection late)."""
        if self.problems:
            assert self.converter is not None
            raise UnconvertibleError(self.problems, self.converter.encoding)

    def copied_as_is(self, connection_ids: Collection[int]) -> bool:
        """Whether every one of these connections is copied byte for byte (a chunk of them may travel whole)."""
        routes = self.routes
        return all((r := routes.get(i)) is not None and r.copied and r.convert is None for i in connection_ids)

    # -- messages -----------------------------------------------------------------------------------------

    def keep_before_start(self, message: RawMessage) -> RawMessage | None:
        """An original logged before --start: itself when it is written now (static transforms), else None (left
        out, or held as the latest of a latched connection until ``release``)."""
        if not self.routes[message.connection.id].copied:
            self._left[message.connection.topic] += 1
            return None
        if message.connection.id not in self.before.connection_ids:
            self._outside += 1
            return None
        return self.before.take(message)

    def release(self) -> list[RawMessage]:
        """The latched messages held from before --start, in log-time order (at --start, or at the end)."""
        return self.before.release() if self.before.holding else []

    def payload(self, message: RawMessage) -> bytes | None:
        """An original's bytes as the output holds them (converted where its route says so); None when it
        does not convert (counted: the summary's damage says how many of its topic were lost)."""
        route = self.routes[message.connection.id]
        if route.convert is None:
            return message.data
        try:
            return route.convert(message.data)
        except MessageConversionError:
            self._lost[message.connection.topic] += 1
            return None

    def leave_out(self, message: RawMessage) -> None:
        """An original not written: its topic is left out, or it is outside the range."""
        if not self.routes[message.connection.id].copied:
            self._left[message.connection.topic] += 1
        else:
            self._outside += 1

    def chunk_plan(
        self,
        first: int,
        last: int,
        connection_ids: frozenset[int],
        transforms: frozenset[int],
        followed: frozenset[int] = frozenset(),
    ) -> tuple[ChunkPlan, frozenset[int]]:
        """How to take a chunk logged from ``first`` to ``last`` holding ``connection_ids`` (``transforms``: the
        connections the job reads transforms from; ``followed``: those whose every message before the range's end
        counts, as switching filters' conditions do): the plan, and for READ the connections worth reading (the
        messages of the others are left out unread)."""
        self._first = first if self._first is None else min(self._first, first)
        self._last = last if self._last is None else max(self._last, last)
        if self.window is None:
            self._resolve(first)
        window = self._window
        if window.holds(first, last):
            return (ChunkPlan.COPY if self.copied_as_is(connection_ids) else ChunkPlan.READ), connection_ids
        if not window.misses(first, last):
            return ChunkPlan.READ, connection_ids
        needed = set()
        if last < window.start:  # what a cut keeps from before --start, and the state conditions hold there
            needed |= {i for i in connection_ids & self.before.connection_ids if self.routes[i].copied}
            needed |= connection_ids & followed
        if self.feeds_tf(last) or self.feeds_tf(first):  # the chunk reaches into the tf window
            needed |= connection_ids & transforms
        return (ChunkPlan.READ, frozenset(needed)) if needed else (ChunkPlan.SKIP, frozenset())

    def skipped(self, connection_counts: dict[int, int]) -> None:
        """Messages of a chunk left unread (or of connections not read in it), by connection: left out."""
        for connection_id, count in connection_counts.items():
            route = self.routes.get(connection_id)
            if route is not None and not route.copied:
                self._left[route.like.topic] += count
            else:
                self._outside += count

    def in_range(self, count: int) -> None:
        """Messages of a chunk copied whole (all in the range)."""
        self._in_range += count

    # -- the end ------------------------------------------------------------------------------------------

    def finish(self) -> CutSummary:
        """Refuse a range that held no message (a stream learns it only now); else what the cut did."""
        if self.trims and self._first is not None and self._last is not None and self._in_range == 0:
            self.time_range.check_overlap(self._window, self._first, self._last)
            raise_empty(self.time_range, self._window, self._first, self._last)
        summary = CutSummary()
        if self.trims and self.window is not None:
            summary.start_ns = self.window.start if self.time_range.start else None
            summary.end_ns = self.window.end
            summary.first_ns = self._first
        for topic in self._why:
            summary.left_out[topic] = {"why": self._why[topic], "messages": self._left[topic]}
        summary.outside_range = self._outside + self.before.passed
        summary.kept_before_start = self.before.kept
        if self.converter is not None and self.converter.converted:
            summary.converted_to = self.converter.encoding
            summary.notes += self.converter.notes
        summary.notes += self.topics.unmatched(self._topics_seen) if not self.topics.everything else []
        return summary

    def losses(self) -> list[tuple[str, int]]:
        """Per topic, the messages that did not convert (they do not decode as their definition)."""
        return sorted(self._lost.items())


def raise_empty(time_range: TimeRange, window: Window, first: int, last: int) -> None:
    """A range that overlaps the recording's span but holds none of its messages (a gap in the recording)."""
    given = " ".join(f"{o} {p.text}" for o, p in (("--start", time_range.start), ("--end", time_range.end)) if p)
    end = describe(window.end, first) if window.end is not None else "the end"
    raise ScanbatchError(
        f"{given}: the recording has no message from {describe(window.start, first)} to {end} "
        f"(it runs from {describe(first)} to {describe(last)}); nothing to write"
    )
