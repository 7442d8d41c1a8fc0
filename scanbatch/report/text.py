"""The run summary as text for people and JSON for CI."""

from __future__ import annotations

import dataclasses
from typing import Any

from scanbatch.job import RunSummary, TopicSummary
from scanbatch.selection.cut import CutSummary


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
            off = f", off for {f.scans_inactive} of {f.scans + f.scans_inactive} scans" if f.scans_inactive else ""
            lines.append(f"    {f.name} [{f.type.split('/')[-1]}]{state}: changed {f.beams_changed} beams{failed}{off}")
            lines += _change_lines(f, summary)
        if topic.cloud_topic:
            missing = f", {topic.clouds_failed} scans without (no transform)" if topic.clouds_failed else ""
            lines.append(f"    clouds -> {topic.cloud_topic}: {topic.clouds_out}{missing}")
    lines += _transform_lines(summary.transforms)
    if summary.selection is not None:
        lines += selection_lines(summary.selection)
    return "\n".join(lines)


def _change_lines(stats: Any, summary: RunSummary) -> list[str]:
    """--replay-params: the recorded parameter changes of a filter, applied or not (time after the first message)."""
    lines = []
    origin = summary.origin_ns or 0
    for change in stats.parameter_changes:
        when = f"{(change.time_ns - origin) / 1e9:.3f} s"
        if change.applied:
            lines.append(f"      {when}: {change.parameter} = {change.value!r}")
        else:
            lines.append(f"      {when}: {change.parameter} = {change.value!r} not applied: {change.why}")
    return lines


def selection_lines(selection: CutSummary) -> list[str]:
    """--start/--end, the topic patterns and a conversion: the range, what was left out and kept, what converted."""
    from scanbatch.selection import describe

    lines = []
    if selection.start_ns is not None or selection.end_ns is not None:
        start = "the start" if selection.start_ns is None else describe(selection.start_ns, selection.first_ns)
        end = "the end" if selection.end_ns is None else describe(selection.end_ns, selection.first_ns)
        lines.append(
            f"  range: {start} to {end}: {selection.outside_range} messages outside it left out, "
            f"{selection.kept_before_start} kept from before it (static transforms, latched topics)"
        )
    if selection.left_out:
        listed = ", ".join(f"{t} ({e['why']}, {e['messages']} messages)" for t, e in selection.left_out.items())
        lines.append(f"  left out: {listed}")
    if selection.converted_to:
        lines.append(f"  converted to {selection.converted_to} messages")
    lines += [f"    {note}" if selection.converted_to else f"  {note}" for note in selection.notes]
    return lines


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
