"""What a filter job did: per run and per scan topic, the counts the CLI prints and ``--json`` gives."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from scanbatch.chain.chain import FilterStats


@dataclass
class TopicSummary:
    topic: str
    output_topic: str
    chain: str
    scans_in: int = 0
    scans_out: int = 0
    scans_dropped: int = 0  # a filter failed them: no output message, as laser_filters publishes none
    scans_undecodable: int = 0  # not a well-formed LaserScan: copied, not filtered
    beams_in: int = 0  # beams of the scans the chain was given
    beams_changed: int = 0  # beams the whole chain changed or cut in the scans it output (see chain_changed)
    beams_dropped: int = 0  # beams of the scans it dropped
    filters: list[FilterStats] = field(default_factory=list)
    cloud_topic: str | None = None  # tf: --cloud-topic
    clouds_out: int = 0
    clouds_failed: int = 0  # filtered scans without a cloud: no transform into the cloud frame

    @property
    def changed_share(self) -> float:
        """The share of the beams in that did not come out as they went in: changed, cut, or dropped."""
        return (self.beams_changed + self.beams_dropped) / self.beams_in if self.beams_in else 0.0


@dataclass
class RunSummary:
    input: str
    output: str
    input_format: str
    output_format: str
    messages_in: int = 0
    messages_written: int = 0
    seconds: float = 0.0
    topics: list[TopicSummary] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  # what was damaged in the input, and what became of it
    data_lost: bool = False  # some of the input could not be read
    transforms: dict[str, Any] = field(default_factory=dict)  # tf: TF messages read, refused, failed lookups
