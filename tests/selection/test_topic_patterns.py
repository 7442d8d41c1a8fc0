"""Topic patterns as mcap filter takes them: full match, repeatable, include or exclude, one-line refusals."""

from __future__ import annotations

import pytest

from scanbatch.errors import ScanbatchError
from scanbatch.selection import TopicSelection

TOPICS = ["/scan", "/scan_rear", "/camera/image", "/camera/info", "/tf", "/tf_static", "/a", "/b"]


def test_include_is_a_full_match_of_any_pattern():
    chosen = TopicSelection.parse(include=["/camera/.*", "/tf"])
    assert [t for t in TOPICS if chosen.keeps(t)] == ["/camera/image", "/camera/info", "/tf"]


def test_exclude_keeps_what_matches_no_pattern():
    chosen = TopicSelection.parse(exclude=["/camera/.*", "/scan"])
    assert [t for t in TOPICS if chosen.keeps(t)] == ["/scan_rear", "/tf", "/tf_static", "/a", "/b"]


def test_alternation_is_a_full_match_of_either_side():
    # the Rust mcap CLI's ^(?:PATTERN)$; the old Go CLI read /a|/b as (^/a)|(/b$)
    chosen = TopicSelection.parse(include=["/a|/b"])
    assert [t for t in [*TOPICS, "/ab", "/xb"] if chosen.keeps(t)] == ["/a", "/b"]


def test_no_pattern_keeps_everything():
    chosen = TopicSelection.parse()
    assert chosen.everything and all(chosen.keeps(t) for t in TOPICS)


def test_include_and_exclude_together_are_refused_as_mcap_does():
    with pytest.raises(ScanbatchError, match=r"^use --include-topic-regex or --exclude-topic-regex, not both"):
        TopicSelection.parse(include=["/a"], exclude=["/b"])


@pytest.mark.parametrize("option", ["include", "exclude"])
def test_a_pattern_that_does_not_compile_is_one_line(option):
    with pytest.raises(ScanbatchError) as err:
        TopicSelection.parse(**{option: ["/ok", "/camera/(image"]})
    assert str(err.value).startswith(f"--{option}-topic-regex '/camera/(image': not a regular expression: missing )")
    assert "\n" not in str(err.value) and err.value.exit_code == 2


def test_patterns_that_match_nothing_are_named():
    chosen = TopicSelection.parse(include=["/scna", "/tf"])
    assert chosen.unmatched(TOPICS) == ["--include-topic-regex '/scna' matches no topic of the recording"]
    assert TopicSelection.parse(exclude=["/x.*"]).unmatched(TOPICS) == [
        "--exclude-topic-regex '/x.*' matches no topic of the recording"
    ]
