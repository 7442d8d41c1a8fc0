"""The resolved range: [start, end) on log time, blocks wholly inside or outside, and a range that misses."""

from __future__ import annotations

import pytest

from scanbatch.errors import ScanbatchError
from scanbatch.selection import EVERYTHING, TimeRange, Window

S = 10**9
FIRST = 1_700_000_000 * S


def test_start_is_kept_and_end_is_not():
    window = TimeRange.parse("10", "20").window(FIRST)
    assert window == Window(FIRST + 10 * S, FIRST + 20 * S)
    assert FIRST + 10 * S in window and FIRST + 20 * S - 1 in window
    assert FIRST + 10 * S - 1 not in window and FIRST + 20 * S not in window
    assert window.before(FIRST) and not window.before(FIRST + 10 * S)


def test_blocks_inside_outside_and_at_the_edges():
    window = Window(100, 200)
    assert window.holds(100, 199) and not window.holds(99, 150) and not window.holds(150, 200)
    assert window.misses(0, 99) and window.misses(200, 300)
    assert not window.misses(0, 100) and not window.misses(199, 300)
    assert Window(100).holds(100, 10**19) and not Window(100).misses(50, 100)


def test_no_range_is_everything_and_needs_no_first_message():
    assert TimeRange.parse(None, None).window(None) is EVERYTHING
    assert TimeRange.parse(None, None).whole
    assert not TimeRange.parse("1700000001", None).needs_first
    assert TimeRange.parse("1700000001", None).window(None) == Window(1_700_000_001 * S)
    assert TimeRange.parse(None, "5").window(None) is EVERYTHING  # a recording without messages


@pytest.mark.parametrize(
    ("start", "end", "words"),
    [
        ("300", None, r"^--start 300 \(2023-11-14T22:18:20Z\) is after the recording's last message \(it runs from "),
        ("1700000200", "1700000300", "is after the recording's last message"),
        (None, "1600000000", r"^--end 1600000000 \(2020-09-13T12:26:40Z\) is not after the recording's first message"),
        (None, "0", r"^--end 0 \(2023-11-14T22:13:20Z\) is not after the recording's first message"),
    ],
)
def test_a_range_that_misses_the_recording_is_refused(start, end, words):
    chosen = TimeRange.parse(start, end)
    with pytest.raises(ScanbatchError, match=words) as err:
        chosen.check_overlap(chosen.window(FIRST), FIRST, FIRST + 120 * S)
    assert "nothing to write" in str(err.value) and err.value.exit_code == 2


def test_a_range_that_overlaps_is_accepted():
    chosen = TimeRange.parse("100", "1h")
    chosen.check_overlap(chosen.window(FIRST), FIRST, FIRST + 120 * S)  # runs past the end: fine
