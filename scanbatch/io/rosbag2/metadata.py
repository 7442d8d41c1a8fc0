"""A ROS 2 bag's metadata.yaml: what scanbatch reads of an input's, and the one it writes (format version 9, as
rosbag2 writes it).

Reading takes only what the bag needs to be read (its storage files, storage, compression, message count,
listed topics and custom_data), within the bounds of scanbatch.bounded_yaml: a hostile file is refused, not
expanded; a metadata.yaml that cannot be used is a problem the reader names before reading the storage files
on their own. The storage keeps each topic's QoS text byte for byte (MCAP channel metadata, the sqlite3 topics
table); version 9 metadata spells the same profiles as a YAML list with named policies, parsed from that text.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

import yaml

from scanbatch import bounded_yaml
from scanbatch.io.records import DamageLog, SourceInfo
from scanbatch.io.rosbag2.folders import STORAGE_SUFFIXES

VERSION = 9
MAX_METADATA_BYTES = 4 << 20  # rosbag2 writes a few kilobytes; PyYAML reads about 70 KB a second
MAX_QOS_BYTES = 64 << 10  # a topic's QoS text: a few hundred bytes per profile
COMPRESSED_SUFFIX = ".zstd"  # per-file compression: bag_0.db3.zstd


class MetadataError(ValueError):
    """A metadata.yaml that cannot be used (its words say why)."""


@dataclass
class BagMetadata:
    """What scanbatch reads of an input bag's metadata.yaml."""

    files: list[Path]  # the storage files it lists, in its order (each is there)
    storage: str  # sqlite3 or mcap
    compression_mode: str = ""  # '', file or message (the format is zstd)
    message_count: int | None = None
    topics: dict[tuple[str, str], str] = field(default_factory=dict)  # (name, type) -> its type hash ('' unknown)
    custom_data: object = None  # as it is: checked by custom_data()


def read_metadata(directory: Path) -> BagMetadata:
    """The metadata.yaml of a bag directory; MetadataError when there is none or it cannot be used."""
    path = directory / "metadata.yaml"
    if not path.is_file():
        raise MetadataError("no metadata.yaml")
    try:
        document = bounded_yaml.load(bounded_yaml.read_text(path, MAX_METADATA_BYTES))
        info = document["rosbag2_bagfile_information"]  # type: ignore[index]
    except (OSError, ValueError, yaml.YAMLError, TypeError, KeyError) as err:
        reason = f"not UTF-8 text ({err.reason})" if isinstance(err, UnicodeDecodeError) else str(err)
        raise MetadataError(f"{path.name}: not a readable rosbag2 metadata.yaml ({reason})") from None
    if not isinstance(info, dict):
        raise MetadataError(f"{path.name}: rosbag2_bagfile_information is not a mapping")
    names = info.get("relative_file_paths")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise MetadataError("metadata.yaml lists no storage files")
    files = [directory / PurePath(name).name for name in names]
    if missing := [f.name for f in files if not f.is_file()]:
        raise MetadataError(f"metadata.yaml lists storage files that are missing: {', '.join(missing)}")
    mode = str(info.get("compression_mode") or "").lower()
    mode = "" if mode == "none" else mode
    compression = str(info.get("compression_format") or "").lower()
    if mode not in ("", "file", "message") or (mode and compression != "zstd"):
        raise MetadataError(f"metadata.yaml: compression {compression or 'none'} in {mode} mode is not supported")
    named = info.get("storage_identifier")
    storage = named if isinstance(named, str) and named in STORAGE_SUFFIXES.values() else None
    if storage is None:  # none named, or another: as the files are named
        storage = STORAGE_SUFFIXES.get(PurePath(files[0].name.removesuffix(COMPRESSED_SUFFIX)).suffix)
        if storage is None:
            raise MetadataError(f"metadata.yaml: storage {named!r} is not supported")
    count = info.get("message_count")
    return BagMetadata(
        files=files,
        storage=storage,
        compression_mode=mode,
        message_count=count if isinstance(count, int) and not isinstance(count, bool) else None,
        topics=_listed_topics(info.get("topics_with_message_count")),
        custom_data=info.get("custom_data"),
    )


def _listed_topics(entries: object) -> dict[tuple[str, str], str]:
    topics: dict[tuple[str, str], str] = {}
    for entry in entries if isinstance(entries, list) else []:
        meta = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if isinstance(meta, dict):
            digest = meta.get("type_description_hash")
            topics[(str(meta.get("name")), str(meta.get("type")))] = digest if isinstance(digest, str) else ""
    return topics


def custom_data(custom: object, damage: DamageLog) -> dict[str, str]:
    """metadata.yaml's ``custom_data``: a mapping of strings; anything else is not carried, with a word."""
    if custom is None or isinstance(custom, dict):
        return {str(k): str(v) for k, v in (custom or {}).items()}
    damage.note(
        f"metadata.yaml: custom_data is a {type(custom).__name__}, not a mapping of strings",
        "it is not carried into OUTPUT",
        lost=False,
    )
    return {}


# -- the QoS profiles ------------------------------------------------------------------------------------

# rmw's policy values, by number (metadata versions 4 to 8 and QoS texts of those days) and by name (version 9)
_POLICIES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown", "best_available"),
}
_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")
_KEYS = (  # in rosbag2's order
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)


def qos_list(text: str) -> list[dict[str, Any]]:
    """Version 9's structured offered_qos_profiles from a QoS text (any version's); [] when it does not parse."""
    if not text or len(text) > MAX_QOS_BYTES:
        return []
    try:
        profiles = bounded_yaml.load(text)
        if not isinstance(profiles, list):
            return []
        return [_profile(profile) for profile in profiles]
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError):
        return []  # a recorder's malformed QoS text: ROS 2 takes a topic without profiles


def _profile(item: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in _KEYS:
        value = item[key]
        if key in _POLICIES:
            out[key] = _policy(_POLICIES[key], value)
        elif key in _TIMES:
            out[key] = {"sec": value["sec"], "nsec": value["nsec"]}
        else:
            out[key] = value
    return out


def _policy(names: tuple[str, ...], value: object) -> str:
    if isinstance(value, int):
        return names[value] if 0 <= value < len(names) else "unknown"
    name = str(value).lower()
    return name if name in names else "unknown"


# -- the metadata.yaml scanbatch writes ------------------------------------------------------------------


@dataclass
class TopicEntry:
    """One topic of the bag as metadata.yaml lists it."""

    name: str
    type: str
    serialization_format: str
    qos_text: str  # offered_qos_profiles as the storage holds it
    type_hash: str
    message_count: int = 0


def bag_information(
    topics: list[TopicEntry],
    files: list[tuple[str, int]],  # relative path, messages
    start_ns: int,
    end_ns: int,
    storage: str,
    compression: tuple[str, str] = ("", ""),  # format, mode
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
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


def dump(information: dict[str, Any]) -> str:
    return yaml.safe_dump(information, sort_keys=False, default_flow_style=False)


def write_metadata(directory: Path, information: dict[str, Any]) -> None:
    """metadata.yaml, written whole under a temporary name first."""
    path = directory / "metadata.yaml"
    temporary = path.with_suffix(".yaml.tmp")
    temporary.write_text(dump({"rosbag2_bagfile_information": information}))
    os.replace(temporary, path)


def compression_mode(source: SourceInfo, storage: str, compression: str | None) -> str:
    """rosbag2's compression mode for the output ('' for none): --compression zstd compresses MCAP storage
    by its chunks (what rosbag2's mcap plugin does itself, and what Foxglove and the mcap CLI read; ros2/rosbag2
    #1533) and sqlite3 storage message by message (the database stays readable row by row); without
    --compression, like the input (a ROS 2 bag's own mode; other families have none)."""
    if compression is None:
        return source.compression_mode
    if compression == "none":
        return ""
    return "storage" if storage == "mcap" else "message"
