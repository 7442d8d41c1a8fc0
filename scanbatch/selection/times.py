"""--start/--end as a user writes them: a point in a recording's log time, relative to its first message or absolute.

Forms, told apart by their text alone (README, "Cutting by time"):

- ``12.5``: a plain number under 1 000 000 000 is seconds after the recording's first message;
- ``90s``, ``1m30s``, ``1h``, ``250ms``: with units (h, min or m, s, ms, us, ns), always after the first message;
- ``1700000012.5``: a plain number of 1 000 000 000 or more is Unix time in seconds (1 000 000 000 s after
  1970 is 2001-09-09, so no recording runs that long and no wall-clock recording starts earlier);
- ``2023-11-14T22:13:32.5Z``, ``2023-11-14 23:13:32+01:00``: ISO 8601 with a time zone (one without is refused:
  local time or UTC is a guess).

Never nanoseconds: a number that would be after the year 9999 as seconds is refused, with the seconds it means
if it was nanoseconds (the mcap CLI's ``--start`` takes nanoseconds, and its users confuse the two).
"""

from __future__ import annotations

import datetime
import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation

from scanbatch.errors import ScanbatchError

NS = 10**9
ABSOLUTE_FROM_S = 10**9  # a plain number at or above this many seconds is Unix time
_LATEST_S = 253402300800  # 10000-01-01T00:00:00Z
_UNITS = {"h": 3600 * NS, "min": 60 * NS, "m": 60 * NS, "s": NS, "ms": 10**6, "us": 10**3, "µs": 10**3, "ns": 1}
_NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)"
_PLAIN = re.compile(_NUMBER)
_PART = re.compile(rf"({_NUMBER})(h|min|ms|us|µs|ns|m|s)")
_WITH_UNITS = re.compile(rf"(?:{_NUMBER}(?:h|min|ms|us|µs|ns|m|s))+")
_ISO = re.compile(r"(\d{4}-\d{2}-\d{2})[T ](\d{2}):(\d{2})(?::(\d{2})(?:[.,](\d+))?)?\s*(Z|z|[+-]\d{2}(?::?\d{2})?)?")


@dataclass(frozen=True)
class TimePoint:
    """A --start or --end value: ``ns`` after the recording's first message (``relative``), or since the epoch."""

    ns: int
    relative: bool
    text: str  # as the user wrote it, for messages

    def resolve(self, first_ns: int) -> int:
        """Nanoseconds since the epoch, given the log time of the recording's first message."""
        return first_ns + self.ns if self.relative else self.ns


def parse_time(text: str, option: str) -> TimePoint:
    """Read one --start/--end value; ScanbatchError (one line, exit 2) naming ``option`` for anything else."""
    value = text.strip()
    if _PLAIN.fullmatch(value):
        return _plain(value, text, option)
    if _WITH_UNITS.fullmatch(value):
        ns = sum(_ns(Decimal(number) * _UNITS[unit]) for number, unit in _PART.findall(value))
        return TimePoint(ns, True, text)
    if match := _ISO.fullmatch(value):
        return TimePoint(_iso_ns(match, text, option), False, text)
    if value.startswith("-"):
        raise ScanbatchError(
            f"{option} {text}: a time cannot be negative (seconds after the first message, or absolute)"
        )
    raise ScanbatchError(
        f"{option} {text}: not a time; give seconds after the first message (12.5, 90s, 1m30s), "
        "Unix time in seconds (1700000012.5) or ISO 8601 with a time zone (2023-11-14T22:13:32Z)"
    )


def _plain(value: str, text: str, option: str) -> TimePoint:
    seconds = Decimal(value)
    if seconds < ABSOLUTE_FROM_S:
        return TimePoint(_ns(seconds * NS), True, text)
    if seconds >= _LATEST_S:
        meant, hint = seconds / NS, ""
        if ABSOLUTE_FROM_S <= meant < _LATEST_S:
            digits = f"{meant:f}"
            hint = f" (if that was nanoseconds: {digits.rstrip('0').rstrip('.') if '.' in digits else digits})"
        raise ScanbatchError(
            f"{option} {text}: as seconds since 1970 that is after the year 9999; scanbatch takes seconds, "
            f"not nanoseconds{hint}"
        )
    return TimePoint(_ns(seconds * NS), False, text)


def _iso_ns(match: re.Match[str], text: str, option: str) -> int:
    date, hour, minute, second, fraction, zone = match.groups()
    if zone is None:
        raise ScanbatchError(
            f"{option} {text}: say which time zone: {match.group(0).strip()}Z for UTC, or an offset such as +01:00"
        )
    if zone in ("Z", "z"):
        zone = "+00:00"
    elif len(zone) == 3:
        zone += ":00"
    elif ":" not in zone:
        zone = f"{zone[:3]}:{zone[3:]}"
    try:
        moment = datetime.datetime.fromisoformat(f"{date}T{hour}:{minute}:{second or '00'}{zone}")
    except ValueError as err:
        raise ScanbatchError(f"{option} {text}: not a date and time ({err})") from None
    whole = int(moment.timestamp())
    return whole * NS + (int((fraction or "0")[:9].ljust(9, "0")))


def _ns(value: Decimal) -> int:
    try:
        return int(value.to_integral_value())
    except InvalidOperation:  # pragma: no cover - the patterns admit only finite numbers
        raise ScanbatchError(f"not a time: {value}") from None


def describe(ns: int, first_ns: int | None = None) -> str:
    """A log time for messages: ISO 8601 UTC, and seconds after the first message when that is known."""
    moment = datetime.datetime.fromtimestamp(ns // NS, tz=datetime.timezone.utc)
    fraction = f"{ns % NS:09d}".rstrip("0")
    iso = moment.strftime("%Y-%m-%dT%H:%M:%S") + (f".{fraction}" if fraction else "") + "Z"
    if first_ns is None:
        return iso
    return f"{(ns - first_ns) / NS:.3f} s after the first message, {iso}"
