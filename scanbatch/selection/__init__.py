"""Which of a recording's messages a run keeps: a time range (--start/--end) and a choice of original topics."""

from scanbatch.selection.latched import BeforeStart
from scanbatch.selection.times import TimePoint, describe, parse_time
from scanbatch.selection.topics import TopicSelection
from scanbatch.selection.window import EVERYTHING, TimeRange, Window

__all__ = ["EVERYTHING", "BeforeStart", "TimePoint", "TimeRange", "TopicSelection", "Window", "describe", "parse_time"]
