"""--start/--end values: every form the README lists, and one-line refusals for the rest."""

from __future__ import annotations

import pytest

from scanbatch.errors import ScanbatchError
from scanbatch.selection import TimeRange, describe, parse_time

S = 10**9


@pytest.mark.parametrize(
    ("text", "ns", "relative"),
    [
        ("12.5", 12_500_000_000, True),
        ("0", 0, True),
        (".25", 250_000_000, True),
        ("999999999.999999999", 999_999_999_999_999_999, True),  # just under the absolute threshold
        ("90s", 90 * S, True),
        ("1m30s", 90 * S, True),
        ("2min", 120 * S, True),
        ("1h", 3600 * S, True),
        ("1h0m0.5s", 3600 * S + S // 2, True),
        ("250ms", 250_000_000, True),
        ("10us", 10_000, True),
        ("7ns", 7, True),
        ("1000000000", 1_000_000_000 * S, False),
        ("1700000012.5", 1_700_000_012_500_000_000, False),
        ("1700000012.123456789", 1_700_000_012_123_456_789, False),  # nanoseconds exactly (no float rounding)
        ("2023-11-14T22:13:32.5Z", 1_700_000_012_500_000_000, False),
        ("2023-11-14T22:13:32.123456789Z", 1_700_000_012_123_456_789, False),
        ("2023-11-14 23:13:32+01:00", 1_700_000_012 * S, False),
        ("2023-11-14T23:13:32+0100", 1_700_000_012 * S, False),
        ("2023-11-14T22:13Z", 1_699_999_980 * S, False),
        (" 12.5 ", 12_500_000_000, True),
    ],
)
def test_forms(text, ns, relative):
    point = parse_time(text, "--start")
    assert (point.ns, point.relative, point.text) == (ns, relative, text)


def test_relative_resolves_from_the_first_message_and_absolute_does_not():
    first = 1_700_000_000 * S
    assert parse_time("12.5", "--start").resolve(first) == first + 12_500_000_000
    assert parse_time("1700000012.5", "--start").resolve(first) == 1_700_000_012_500_000_000


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("1700000012500000000", "scanbatch takes seconds, not nanoseconds (if that was nanoseconds: 1700000012.5)"),
        ("99999999999999999999999", "after the year 9999; scanbatch takes seconds, not nanoseconds"),
        ("2023-11-14T22:13:32", "say which time zone: 2023-11-14T22:13:32Z for UTC, or an offset such as +01:00"),
        ("-5", "a time cannot be negative"),
        ("-5s", "a time cannot be negative"),
        ("soon", "not a time; give seconds after the first message (12.5, 90s, 1m30s)"),
        ("1h30", "not a time"),
        ("12,5", "not a time"),
        ("2023-13-14T22:13:32Z", "not a date and time"),
        ("", "not a time"),
    ],
)
def test_refusals_are_one_line_naming_the_option(text, words):
    with pytest.raises(ScanbatchError) as err:
        parse_time(text, "--end")
    message = str(err.value)
    assert message.startswith(f"--end {text}:") and words in message and "\n" not in message
    assert err.value.exit_code == 2


def test_start_not_before_end_is_refused_before_the_recording_is_read():
    with pytest.raises(ScanbatchError, match=r"^--start 20 is not before --end 10s$"):
        TimeRange.parse("20", "10s")
    with pytest.raises(ScanbatchError, match="not before"):
        TimeRange.parse("1700000012", "1700000012")


def test_mixed_kinds_are_ordered_once_the_first_message_is_known():
    chosen = TimeRange.parse("1700000012", "5")  # absolute start, relative end: fine until resolved
    with pytest.raises(ScanbatchError, match=r"^--start 1700000012 is not before --end 5: 12\.000 s after"):
        chosen.window(1_700_000_000 * S)
    assert chosen.window(1_700_000_010 * S).start == 1_700_000_012 * S


def test_describe_gives_utc_and_seconds_after_the_first():
    assert describe(1_700_000_012_500_000_000) == "2023-11-14T22:13:32.5Z"
    assert describe(1_700_000_012 * S, 1_700_000_000 * S) == "12.000 s after the first message, 2023-11-14T22:13:32Z"
