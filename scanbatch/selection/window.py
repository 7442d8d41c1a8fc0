"""The time range of a run: --start/--end resolved against the recording, and what lies inside it.

The range is [start, end) on log time, as ``mcap filter`` cuts: a message logged at ``start`` is kept, one at
``end`` is not. A range that misses the recording altogether is refused (exit 2): an empty output is never what
a cut was for, and a dataset job learns at once which recording was shorter than it thought.
"""

from __future__ import annotations

from dataclasses import dataclass

from scanbatch.errors import ScanbatchError
from scanbatch.selection.times import TimePoint, describe, parse_time


@dataclass(frozen=True)
class Window:
    """[start, end) in nanoseconds since the epoch; ``end`` None: no end."""

    start: int = 0
    end: int | None = None

    def __contains__(self, log_time: int) -> bool:
        return self.start <= log_time and (self.end is None or log_time < self.end)

    def before(self, log_time: int) -> bool:
        return log_time < self.start

    def holds(self, first: int, last: int) -> bool:
        """Whether a block of messages logged from ``first`` to ``last`` (inclusive) lies wholly inside."""
        return self.start <= first and (self.end is None or last < self.end)

    def misses(self, first: int, last: int) -> bool:
        """Whether a block of messages logged from ``first`` to ``last`` (inclusive) lies wholly outside."""
        return last < self.start or (self.end is not None and first >= self.end)


EVERYTHING = Window()


@dataclass(frozen=True)
class TimeRange:
    """--start and --end as given (either may be missing), before the recording's first log time is known."""

    start: TimePoint | None = None
    end: TimePoint | None = None

    @classmethod
    def parse(cls, start: str | None, end: str | None) -> TimeRange:
        """Read both values; refuse a start not before the end where that shows without the recording."""
        chosen = cls(
            parse_time(start, "--start") if start is not None else None,
            parse_time(end, "--end") if end is not None else None,
        )
        if chosen.start and chosen.end and chosen.start.relative == chosen.end.relative:
            chosen._check_order(chosen.start.ns, chosen.end.ns, None)
        return chosen

    @property
    def whole(self) -> bool:
        """No --start and no --end: every message."""
        return self.start is None and self.end is None

    @property
    def needs_first(self) -> bool:
        """Whether a value counts from the recording's first message."""
        return any(p is not None and p.relative for p in (self.start, self.end))

    def window(self, first_ns: int | None) -> Window:
        """The range in log time; ``first_ns``: the first message's log time (None only when nothing counts from
        it, or the recording has no messages: then the range is the whole)."""
        if self.whole or (first_ns is None and self.needs_first):
            return EVERYTHING
        base = first_ns or 0
        start = self.start.resolve(base) if self.start else 0
        end = self.end.resolve(base) if self.end else None
        if end is not None:
            self._check_order(start, end, first_ns)
        return Window(start, end)

    def check_overlap(self, window: Window, first_ns: int, last_ns: int) -> None:
        """Refuse a range that misses every message logged from ``first_ns`` to ``last_ns``."""
        if not window.misses(first_ns, last_ns):
            return
        span = f"{describe(first_ns)} to {describe(last_ns)}"
        if last_ns < window.start and self.start is not None:
            where = f"after the recording's last message (it runs from {span}, {(last_ns - first_ns) / 1e9:.3f} s)"
            raise ScanbatchError(f"--start {self.start.text} ({describe(window.start)}) is {where}; nothing to write")
        assert self.end is not None and window.end is not None
        raise ScanbatchError(
            f"--end {self.end.text} ({describe(window.end)}) is not after the recording's first message "
            f"(it runs from {span}); nothing to write"
        )

    def _check_order(self, start: int, end: int, first_ns: int | None) -> None:
        if start < end:
            return
        assert self.start is not None and self.end is not None
        where = "" if first_ns is None else f": {describe(start, first_ns)} and {describe(end, first_ns)}"
        raise ScanbatchError(f"--start {self.start.text} is not before --end {self.end.text}{where}")
