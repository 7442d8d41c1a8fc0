"""The run summary as text for people and JSON for CI."""

from __future__ import annotations

import dataclasses
from typing import Any

from scanbatch.job import RunSummary, TopicSummary


def summary_dict(summary: RunSummary) -> dict[str, Any]:
    """The summary as plain data: per topic scans in/out/dropped, beams in and changed by the whole chain
    (with their share), and per filter what it changed."""
    data = dataclasses.asdict(summary)
    for topic, row in zip(summary.topics, data["topics"], strict=True):
        row["changed_share"] = round(topic.changed_share, 6)
    return data


def totals_line(topic: TopicSummary) -> str:
    """What the whole chain did to a topic's beams (per-filter counts overlap: a later filter may refill
    what an earlier one removed)."""
    dropped = f" and {topic.beams_dropped} in dropped scans" if topic.beams_dropped else ""
    return (
        f"{topic.beams_in} beams in; the chain changed {topic.beams_changed}{dropped} "
        f"({100 * topic.changed_share:.2f}%)"
    )


def over_limit(summary: RunSummary, max_changed: float) -> list[str]:
    """``--max-changed PCT``: a line for every topic whose chain changed more than PCT % of its beams."""
    return [
        f"{topic.topic}: the chain changed {100 * topic.changed_share:.2f}% of its beams, more than "
        f"--max-changed {max_changed:g}%"
        for topic in summary.topics
        if 100 * topic.changed_share > max_changed
    ]


def summary_text(summary: RunSummary) -> str:
    rate = summary.messages_in / summary.seconds if summary.seconds > 0 else 0.0
    lines = [
        f"{summary.input} ({summary.input_format}) -> {summary.output} ({summary.output_format}): "
        f"{summary.messages_in} messages read, {summary.messages_written} written "
        f"in {summary.seconds:.2f} s ({rate:,.0f} msg/s)"
    ]
    if not summary.topics:
        lines.append("  no LaserScan topic was filtered")
    for topic in summary.topics:
        extra = f", {topic.scans_undecodable} undecodable (copied unfiltered)" if topic.scans_undecodable else ""
        lines.append(
            f"  {topic.topic} -> {topic.output_topic}: {topic.scans_in} scans in, {topic.scans_out} out, "
            f"{topic.scans_dropped} dropped by the chain{extra}"
        )
        lines.append(f"    {totals_line(topic)}")
        for f in topic.filters:
            state = "" if f.enabled else " (disabled)"
            failed = f", failed {f.scans_failed} scans" if f.scans_failed else ""
            lines.append(f"    {f.name} [{f.type.split('/')[-1]}]{state}: changed {f.beams_changed} beams{failed}")
        if topic.cloud_topic:
            missing = f", {topic.clouds_failed} scans without (no transform)" if topic.clouds_failed else ""
            lines.append(f"    clouds -> {topic.cloud_topic}: {topic.clouds_out}{missing}")
    lines += _transform_lines(summary.transforms)
    return "\n".join(lines)


def _transform_lines(transforms: dict[str, Any]) -> list[str]:
    """tf: TF messages read, transforms refused, and why lookups failed."""
    if not transforms:
        return []
    read = ", ".join(f"{n} on {topic}" for topic, n in transforms["messages"].items()) or "none"
    lines = [f"  transforms: TF messages {read}"]
    if transforms["undecodable"]:
        lines.append(f"    {transforms['undecodable']} TF messages could not be decoded (skipped)")
    lines += [f"    refused {n}: {why}" for why, n in transforms["rejected"].items()]
    lines += [f"    {n} scans failed: {why}" for why, n in transforms["lookup_failures"].items()]
    return lines
