"""ROS1 ⇄ ROS 2 conversion of a recording's connections, decided once per connection before any message.

A converted connection is the one a writer of the other encoding creates: the type named that encoding's
way, its definition made by rosbags from the recording's own definition (ROS 2 message text with its RIHS01
hash, or ROS1 text with its md5sum), and the metadata mapped as rosbags-convert maps it:

- ROS1 -> ROS 2: a latched topic gets one transient-local profile (scanbatch.latching.LATCHED_QOS), any other
  none (rosbag2 offers its defaults on playback); callerid and header.seq have no place in ROS 2. Several
  ROS1 publishers of one topic become one ROS 2 topic, latched if any of them is (when the recording lists
  its connections up front; in a stream the first publisher decides, and a later one that disagrees is noted).
- ROS 2 -> ROS1: latched when any offered profile is transient-local; no callerid; header.seq is 0; the rest
  of the QoS (reliability, history, deadlines) has no place in ROS1.

A type that cannot be converted is reported by ``Converter.plan`` as an ``Unconvertible`` reason; the job
gathers them into one ``UnconvertibleError`` line before it writes any message (or, with
--skip-unconvertible, leaves those topics out and says so).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

from scanbatch.convert import types as typesys
from scanbatch.convert.messages import Convert, converter
from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, family_of
from scanbatch.latching import QOS_KEY, is_latched, ros2_qos
from scanbatch.scan_definition import DefinitionError, transcoder_for

ROS_ENCODINGS = ("ros1", "cdr")
_WORDS = {"ros1": "ROS1", "cdr": "ROS 2 (cdr)"}
PROFILES = {"ros1": "ros1", "cdr": "ros2"}  # an MCAP header's profile for messages of an encoding


class Unconvertible(Exception):
    """Why one connection cannot be converted (one clause)."""


class UnconvertibleError(ScanbatchError):
    """Topics whose messages cannot be converted to the output's encoding: one line naming them all, exit 2."""

    def __init__(self, problems: list[tuple[Connection, str]], encoding: str) -> None:
        listed = "; ".join(f"{c.topic} ({c.msgtype or 'no type'}: {why})" for c, why in problems)
        super().__init__(
            f"cannot convert to {_WORDS.get(encoding, encoding)} messages: {listed}; "
            "leave them out with --skip-unconvertible"
        )
        self.problems = problems


@dataclass(frozen=True)
class Conversion:
    """How one input connection's messages reach the output: the connection the writer creates, and the
    function that re-serialises each message (raising MessageConversionError for one that does not decode)."""

    connection: Connection
    convert: Convert


@dataclass(frozen=True)
class _TypePlan:
    """What a type converts to, shared by every connection of that definition."""

    msgtype: str
    msgdef: str
    schema_encoding: str
    digest: str
    convert: Convert


class Converter:
    """Converts a run's connections to ``encoding`` (ros1 or cdr) for a writer of ``family``."""

    def __init__(self, encoding: str, family: str) -> None:
        if encoding not in ROS_ENCODINGS:
            raise ValueError(f"no conversion to {encoding!r}")
        self.encoding = encoding
        self.family = family
        self._row = family_of(family)
        self.notes: list[str] = []  # what the conversion could not carry, each said once (for the summary)
        self._plans: dict[tuple[str, str, str, str, bool], _TypePlan | str] = {}
        self._latched: dict[str, bool] = {}  # topic -> whether its converted topic is latched (ROS 2 outputs)
        self.converted = 0  # connections converted

    def needs(self, connection: Connection) -> bool:
        """Whether ``connection`` cannot travel as it is: a ROS encoding other than the output's, or (into a bag,
        which holds one encoding) any other encoding. MCAP holds any other encoding as it is."""
        if connection.encoding == self.encoding:
            return False
        return connection.encoding in ROS_ENCODINGS or self._row.encoding is not None

    def prepare(self, connections: Iterable[Connection]) -> None:
        """Learn every connection a recording lists up front: a ROS 2 topic is latched if any ROS1 publisher is."""
        if self.encoding == "cdr":
            for connection in connections:
                if self.needs(connection):
                    latched = self._latched.get(connection.topic, False) or is_latched(connection)
                    self._latched[connection.topic] = latched

    def plan(self, connection: Connection) -> Conversion:
        """The conversion of ``connection`` (which ``needs`` it); Unconvertible when it cannot be converted."""
        if not self.needs(connection):
            raise ValueError(f"{connection.topic} needs no conversion")
        if connection.encoding not in ROS_ENCODINGS:
            raise Unconvertible(f"{connection.encoding or 'unknown'} messages, which a ROS bag cannot hold")
        if not connection.msgtype:
            raise Unconvertible("no schema, so no type to convert")
        plan = self._type_plan(connection)
        metadata = self._metadata(connection)
        self.converted += 1
        self._note_once(self._carried_note())
        converted = dataclasses.replace(
            connection,
            msgtype=plan.msgtype,
            encoding=self.encoding,
            msgdef=plan.msgdef,
            schema_encoding=plan.schema_encoding,
            digest=plan.digest,
            metadata=metadata,
            native=None,
        )
        return Conversion(converted, plan.convert)

    # -- types -------------------------------------------------------------------------------------------

    def _type_plan(self, connection: Connection) -> _TypePlan:
        scan = _standard_scan(connection)
        key = (connection.msgtype, connection.msgdef, connection.schema_encoding, connection.encoding, scan)
        plan = self._plans.get(key)
        if plan is None:
            try:
                plan = self._new_plan(connection, scan)
            except typesys.TypeProblem as problem:
                plan = str(problem)
            self._plans[key] = plan
        if isinstance(plan, str):
            raise Unconvertible(plan)
        return plan

    def _new_plan(self, connection: Connection, scan: bool) -> _TypePlan:
        types, origin = typesys.own_types(
            connection.msgtype, connection.msgdef, connection.schema_encoding, connection.encoding
        )
        name = typesys.ros2_name(connection.msgtype)
        if name not in types:
            raise typesys.TypeProblem("its definition does not define it")
        if origin:
            self._note_once(
                f"{connection.msgtype}: the recording holds no definition of it; rosbags' {origin} one is used"
            )
        if self.encoding == "cdr":
            target = typesys.RENAMES.get(name, name)
            store = typesys.wire_store(typesys.renamed(types, name, target), target, lazy=scan)
            text = store.generate_msgdef(target, ros_version=2)[0]
            try:
                digest = store.hash_rihs01(target)
            except Exception:  # a type rosbags cannot hash: the output says it does not know (as rosbag2 may)
                digest = ""
            return _TypePlan(target, text, "ros2msg", digest, converter(store, target, True, scan))
        store = typesys.wire_store(types, name, lazy=scan)
        text, md5 = typesys.ros1_store(types).generate_msgdef(name, ros_version=1)
        if "<=" in connection.msgdef:
            self._note_once(f"{connection.msgtype}: its bounded strings and sequences are unbounded in ROS1")
        genuine = typesys.noetic_md5(name)
        if genuine is not None and genuine != md5:
            self._note_once(
                f"{connection.msgtype}: its ROS1 md5sum from the recording's ROS 2 definition ({md5}) is not "
                f"ROS1 Noetic's ({genuine}; the field names differ): ROS1 nodes will not take it on playback"
            )
        return _TypePlan(typesys.ros1_name(name), text, "ros1msg", md5, converter(store, name, False, scan))

    # -- metadata ----------------------------------------------------------------------------------------

    def _metadata(self, connection: Connection) -> dict[str, str]:
        latched = is_latched(connection)
        if self.encoding == "ros1":
            yes, no = self._row.latched_words  # MCAP's ros1 profile spells them true/false, a bag 1/0
            return {"latching": yes if latched else no}
        topic_latched = self._latched.setdefault(connection.topic, latched)
        if topic_latched != latched:
            self._note_once(
                f"{connection.topic}: its ROS1 publishers disagree on latching; the ROS 2 topic takes the first's "
                f"({'latched' if topic_latched else 'not latched'})"
            )
        return {QOS_KEY: ros2_qos(topic_latched)}

    def _carried_note(self) -> str:
        if self.encoding == "cdr":
            return "ROS1 -> ROS 2: header.seq and callerid have no place in ROS 2 and are not carried"
        return (
            "ROS 2 -> ROS1: header.seq is 0, and QoS beyond latching (reliability, history, deadlines) has no place "
            "in ROS1"
        )

    def _note_once(self, note: str) -> None:
        if note not in self.notes:
            self.notes.append(note)


def _standard_scan(connection: Connection) -> bool:
    """A LaserScan that scanbatch's codec reads (its splice converts it)."""
    if not connection.is_laserscan:
        return False
    try:
        return transcoder_for(connection) is None
    except DefinitionError:
        return False
