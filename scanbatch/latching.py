"""Latched topics as each family records them, and the QoS text a ROS 2 output gives a latched ROS1 topic.

A ROS1 publisher is latched when its connection header says ``latching=1`` (MCAP's ros1 profile spells it
``true``); a ROS 2 topic is latched-like when one of its offered QoS profiles has transient-local
durability (``durability: 1`` in rosbag2's metadata versions up to 8, ``transient_local`` from 9 on).
"""

from __future__ import annotations

import functools

import yaml

from scanbatch import bounded_yaml
from scanbatch.io import Connection

QOS_KEY = "offered_qos_profiles"
TRANSIENT_LOCAL = (1, "transient_local")

# The profile rosbags-convert gives a latched ROS1 topic (rosbags.convert.converter.LATCH), in the form rosbag2
# stores offered QoS profiles from metadata version 9 on: reliable, transient-local, history and depth unknown (as
# a recorder learns them from discovery), durations at Foxy FastRTPS's "infinite", which rosbag2 reads as infinite.
_INFINITE = "\n    nsec: 4294967295\n    sec: 2147483647"
LATCHED_QOS = (
    "- avoid_ros_namespace_conventions: false\n"
    f"  deadline:{_INFINITE}\n"
    "  depth: 0\n"
    "  durability: transient_local\n"
    "  history: unknown\n"
    f"  lifespan:{_INFINITE}\n"
    "  liveliness: automatic\n"
    f"  liveliness_lease_duration:{_INFINITE}\n"
    "  reliability: reliable"
)
UNLATCHED_QOS = "[]"  # no profiles: rosbag2 offers its defaults on playback, as rosbags-convert writes it


def is_latched(connection: Connection) -> bool:
    """Whether the input recorded ``connection`` as latched (ROS1) or transient-local (ROS 2)."""
    if connection.encoding == "ros1" or "latching" in connection.metadata:
        return connection.metadata.get("latching", "").strip().lower() in ("1", "true")
    return qos_is_latched(connection.metadata.get(QOS_KEY, ""))


@functools.lru_cache(maxsize=256)
def qos_is_latched(text: str) -> bool:
    """Whether any profile of an offered_qos_profiles text (any metadata version's) is transient-local; False
    for a text that does not parse (ROS 2 then takes the topic without profiles)."""
    if not text.strip():
        return False
    try:
        profiles = bounded_yaml.load(text)
    except yaml.YAMLError:
        return False
    if not isinstance(profiles, list):
        return False
    return any(isinstance(p, dict) and p.get("durability") in TRANSIENT_LOCAL for p in profiles)


def ros2_qos(latched: bool) -> str:
    """The offered_qos_profiles text of a ROS1 topic written into a ROS 2 output (as rosbags-convert maps it)."""
    return LATCHED_QOS if latched else UNLATCHED_QOS
