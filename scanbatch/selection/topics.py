"""--include-topic-regex / --exclude-topic-regex: which original topics a run copies, as ``mcap filter`` chooses.

Each pattern is a Python regular expression that must match the whole topic name (``re.fullmatch``, as the
mcap CLI compiles ``^(?:PATTERN)$``); the options repeat, a topic is kept when it matches any include (or no
exclude), and, as in the mcap CLI, one run takes includes or excludes, not both. Filtered scans, clouds and
transforms read for frame-aware filters are not chosen here: the job reads and writes those whatever the
originals' selection.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from scanbatch.errors import ScanbatchError

INCLUDE = "--include-topic-regex"
EXCLUDE = "--exclude-topic-regex"


@dataclass(frozen=True)
class TopicSelection:
    """The patterns of one run; no pattern at all keeps every topic."""

    include: tuple[re.Pattern[str], ...] = ()
    exclude: tuple[re.Pattern[str], ...] = ()

    @classmethod
    def parse(cls, include: Sequence[str] = (), exclude: Sequence[str] = ()) -> TopicSelection:
        """Compile the patterns; ScanbatchError (one line, exit 2) for one that does not compile, or for both
        options at once."""
        if include and exclude:
            raise ScanbatchError(f"use {INCLUDE} or {EXCLUDE}, not both (as mcap filter)")
        return cls(tuple(_compile(p, INCLUDE) for p in include), tuple(_compile(p, EXCLUDE) for p in exclude))

    @property
    def everything(self) -> bool:
        return not self.include and not self.exclude

    def keeps(self, topic: str) -> bool:
        if self.include:
            return any(p.fullmatch(topic) for p in self.include)
        return not any(p.fullmatch(topic) for p in self.exclude)

    def unmatched(self, topics: Iterable[str]) -> list[str]:
        """Warnings for the patterns that match none of ``topics`` (a typo would silently keep or drop all)."""
        names = list(topics)
        option, patterns = (INCLUDE, self.include) if self.include else (EXCLUDE, self.exclude)
        return [
            f"{option} {p.pattern!r} matches no topic of the recording"
            for p in patterns
            if not any(p.fullmatch(t) for t in names)
        ]


def _compile(pattern: str, option: str) -> re.Pattern[str]:
    try:
        return re.compile(pattern)
    except re.error as err:
        raise ScanbatchError(f"{option} {pattern!r}: not a regular expression: {err}") from None
