"""The metadata.yaml of a ROS 2 bag scanbatch writes (format version 9, as rosbag2 and rosbags write it).

The storage file keeps each topic's QoS text byte for byte (MCAP channel metadata, the sqlite3 topics table);
version 9 metadata spells the same profiles as a YAML list with named policies, parsed from that text.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

VERSION = 9


@dataclass
class TopicEntry:
    """One topic of the bag as metadata.yaml lists it."""

    name: str
    type: str
    serialization_format: str
    qos_text: str  # offered_qos_profiles as the storage holds it
    type_hash: str
    message_count: int = 0


def qos_list(text: str) -> list:
    """Version 9's structured offered_qos_profiles from a QoS text (any version's); [] when it does not parse."""
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

    try:
        return dump_qos_v9(parse_qos(text))
    except Exception:  # a recorder's malformed QoS text: ROS 2 takes a topic without profiles
        return []


def bag_information(
    topics: list[TopicEntry],
    files: list[tuple[str, int]],  # relative path, messages
    start_ns: int,
    end_ns: int,
    storage: str,
    compression: tuple[str, str] = ("", ""),  # format, mode
    custom_data: dict[str, str] | None = None,
) -> dict:
    """The ``rosbag2_bagfile_information`` mapping."""
    count = sum(topic.message_count for topic in topics)
    start, duration = (start_ns, end_ns - start_ns) if count else (0, 0)
    return {
        "version": VERSION,
        "storage_identifier": storage,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": topic.name,
                    "type": topic.type,
                    "serialization_format": topic.serialization_format,
                    "offered_qos_profiles": qos_list(topic.qos_text),
                    "type_description_hash": topic.type_hash,
                },
                "message_count": topic.message_count,
            }
            for topic in topics
        ],
        "compression_format": compression[0],
        "compression_mode": compression[1],
        "relative_file_paths": [path for path, _ in files],
        "files": [
            {
                "path": path,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": messages,
            }
            for path, messages in files
        ],
        "custom_data": dict(custom_data or {}) or None,
        "ros_distro": "scanbatch",
    }


def dump(information: dict) -> str:
    return yaml.safe_dump(information, sort_keys=False, default_flow_style=False)


def write_metadata(directory: Path, information: dict) -> None:
    """metadata.yaml, written whole under a temporary name first."""
    path = directory / "metadata.yaml"
    temporary = path.with_suffix(".yaml.tmp")
    temporary.write_text(dump({"rosbag2_bagfile_information": information}))
    os.replace(temporary, path)
