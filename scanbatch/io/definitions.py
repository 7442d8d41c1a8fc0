"""Message definitions as writers of another family need them: an original's travels verbatim, never parsed.

Only a topic scanbatch writes itself (filtered scans) may need a definition scanbatch knows: a ROS1 bag of
2010 defines sensor_msgs/LaserScan with ``MSG: roslib/Header``, which modern readers cannot resolve, so
its filtered topic carries today's definition of the same type (the md5sum, and so the wire format, is the
same).
"""

from __future__ import annotations

import dataclasses
import functools

from scanbatch.errors import ScanbatchError
from scanbatch.io.records import Connection

_SCHEMA_ENCODINGS = ("ros2msg", "ros2idl")


@dataclasses.dataclass(frozen=True)
class Ros2Definition:
    """What a ROS 2 bag stores of a topic's type: its definition text, that text's encoding ('' with an empty text
    when the input has no definition, as rosbag2 stores it) and the RIHS01 type hash ('' when unknown)."""

    text: str
    encoding: str
    type_hash: str


def check_ros2_topic(like: Connection) -> None:
    """A ROS 2 bag holds cdr messages of a named type; refuse (one line, exit 2) what it cannot hold."""
    if like.encoding != "cdr":
        ros1 = " (converting between ROS1 and ROS 2 serialisation is not supported)" if like.encoding == "ros1" else ""
        raise ScanbatchError(f"{like.topic} holds {like.encoding} messages; a ROS 2 bag holds cdr messages only{ros1}")
    if not like.msgtype:
        raise ScanbatchError(f"{like.topic} has no schema, so no type; a ROS 2 bag needs each topic's type")


def ros2_definition(like: Connection) -> Ros2Definition:
    """The input's definition of ``like`` as it is, with its type hash: the input's (even when it says ''), else
    computed when the definition is ROS 2 message text that rosbags parses, else ''."""
    encoding = like.schema_encoding if like.schema_encoding in _SCHEMA_ENCODINGS else ""
    if not encoding and like.msgdef and like.encoding == "cdr":
        encoding = "ros2msg"  # an MCAP channel that names no schema encoding for its text
    text = like.msgdef if encoding else ""
    digest = like.digest if like.digest.startswith("RIHS01_") else like.metadata.get("topic_type_hash")
    if digest is None:  # the input names no hash (one that says '' keeps it)
        digest = _rihs01(like.msgtype, text) if encoding == "ros2msg" else ""
    return Ros2Definition(text, encoding, digest)


def _rihs01(msgtype: str, text: str) -> str:
    """The RIHS01 hash of a ROS 2 message definition, or '' when rosbags cannot parse it (it is never needed)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    try:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, msgtype))
        return store.hash_rihs01(msgtype)
    except Exception:  # service types, types rosbags' parser does not take: the hash stays unknown
        return ""


def modern_laserscan(like: Connection) -> Connection:
    """The connection a ROS1 filtered scan topic is created like: ``like`` itself, or, when its definition embeds
    ``MSG: roslib/Header`` (ROS before 2011), ``like`` with today's sensor_msgs/LaserScan definition of the
    same md5sum (and no native record, so writers build the connection from these fields)."""
    if like.encoding != "ros1" or "MSG: roslib/Header" not in like.msgdef:
        return like
    text, md5 = _noetic_laserscan()
    if like.digest and like.digest != md5:
        return like  # another wire format: left as the input has it
    return dataclasses.replace(like, msgdef=text, digest=md5, native=None)


@functools.lru_cache(maxsize=1)
def _noetic_laserscan() -> tuple[str, str]:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC).generate_msgdef("sensor_msgs/msg/LaserScan")
