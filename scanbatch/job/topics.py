"""The topics a user names: each must be in the recording and hold LaserScans, said the same way everywhere."""

from __future__ import annotations

import difflib
from collections.abc import Mapping

from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection


def did_you_mean(word: str, choices: list[str]) -> str:
    """``; did you mean X?`` for the closest of ``choices`` (a missing slash, a typo), or ''."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""


def scan_topic_error(topic: str, seen: Mapping[str, Connection], hint: str = "") -> ScanbatchError | None:
    """Why ``topic`` is no LaserScan topic of a recording whose connections are ``seen`` (None: it is one)."""
    connection = seen.get(topic)
    if connection is not None and connection.is_laserscan:
        return None
    scans = sorted(t for t, c in seen.items() if c.is_laserscan)
    listed = f"(LaserScan topics: {', '.join(scans) or 'none'})"
    if connection is None:
        return ScanbatchError(f"topic {topic} is not in the recording{did_you_mean(topic, scans)} {listed}{hint}")
    kind = connection.msgtype or "messages without a schema"
    return ScanbatchError(f"topic {topic} holds {kind}, not sensor_msgs/LaserScan {listed}{hint}")


def check_scan_topic(topic: str, seen: Mapping[str, Connection], hint: str = "") -> None:
    """Raise ``scan_topic_error`` when there is one."""
    error = scan_topic_error(topic, seen, hint)
    if error is not None:
        raise error


def taken_error(topic: str) -> ScanbatchError:
    """An output topic the input already has."""
    return ScanbatchError(
        f"the input already has topic {topic}, where filtered scans would go; "
        "choose another name with --output-topic SRC=DST or use --replace"
    )
