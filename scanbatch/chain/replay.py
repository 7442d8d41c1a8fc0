"""Recorded parameter changes (``--replay-params``): what a tuning session left in the recording, as reconfigure
calls for the filters of a chain (scanbatch.chain.activity.ParamQueue), each from its log time on.

ROS1: every filter with a .cfg runs a dynamic_reconfigure server in the node's private namespace under its
name, which publishes its whole config (latched, ``dynamic_reconfigure/Config``) on
``/<node>/<filter name>/parameter_updates`` at start-up and after each change. ROS 2: ``/parameter_events``
(``rcl_interfaces/msg/ParameterEvent``) carries, per event of the node, the parameters declared
(``new_parameters``, at start-up) and those set (``changed_parameters``), named ``filterN.params.NAME``
(N: the filter's place in the chain).

The start-up state is never applied: the chain file's values hold until the first recorded change. In ROS1
it is the server's start-up burst (the .cfg defaults, then the chain's values, within milliseconds), or the
latched message a recording started later receives: every message of a topic within ``BURST_NS`` of its
first. In ROS 2 it is the ``new_parameters``. Where it differs from the chain file, a warning says so (the
robot ran another chain, or was tuned before the recording began). A later ROS1 message is a reconfigure
call with the whole config (as the C++ callback receives it); what changed is what differs from the message
before it. A ROS 2 event's ``changed_parameters`` are one call.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

from scanbatch.chain.activity import ParamCall, ParamQueue, same
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.messages import MessageReader, ros2_name
from scanbatch.errors import ScanbatchError
from scanbatch.io import Connection, RawMessage
from scanbatch.scan import NS

DEFAULT_NODE = "scan_to_scan_filter_chain"
BURST_NS = NS  # a dynamic_reconfigure server's start-up messages come within milliseconds of each other
PARAMETER_EVENTS = "/parameter_events"
_CONFIG = "dynamic_reconfigure/msg/Config"
_EVENT = "rcl_interfaces/msg/ParameterEvent"
_NAME = re.compile(r"(?:^|\.)filter(\d+)\.params\.(.+)$")
_VALUE_FIELDS = {  # rcl_interfaces/msg/ParameterType -> the ParameterValue field holding the value
    1: "bool_value",
    2: "integer_value",
    3: "double_value",
    4: "string_value",
    5: "byte_array_value",
    6: "bool_array_value",
    7: "integer_array_value",
    8: "double_array_value",
    9: "string_array_value",
}


def replay_node(config: ChainConfig, given: str | None) -> str:
    """The fully qualified name of the node whose recorded changes a chain replays: the node the chain file
    names for it (``--node`` picks it), else ``given``, else scan_to_scan_filter_chain."""
    if config.node and "*" not in config.node:
        return config.node
    return "/" + (given or DEFAULT_NODE).strip("/")


class _Ros1Topic:
    """One filter's parameter_updates topic: where its start-up burst ends, and its last config."""

    def __init__(self, queue: ParamQueue) -> None:
        self.queue = queue
        self.first_ns: int | None = None
        self.started = False  # the start-up burst is over
        self.previous: dict[str, Any] = {}

    def add(self, log_time: int, values: dict[str, Any]) -> None:
        if self.first_ns is None:
            self.first_ns = self.queue.startup_ns = log_time
        self.started = self.started or log_time - self.first_ns > BURST_NS
        if not self.started:
            self.queue.startup = values
        else:
            changed = {k: v for k, v in values.items() if k not in self.previous or not same(self.previous[k], v)}
            self.queue.add(ParamCall(log_time, values, changed))
        self.previous = values


class Replay:
    """The recorded parameter changes for the chains of a run, per (node, filter): ``queues_for`` gives a chain
    its ParamQueues; the job shows ``watch`` every connection and ``add`` every message of those it watches."""

    def __init__(self, chains: Iterable[tuple[str, ChainConfig]]) -> None:
        self._filters: dict[str, tuple[str, ...]] = {}  # node -> the names of its chain's filters, in order
        self._queues: dict[tuple[str, int], ParamQueue] = {}
        self._ros1: dict[str, _Ros1Topic] = {}  # /<node>/<filter>/parameter_updates -> its state
        self.readers: dict[int, MessageReader] = {}  # watched connection id -> its reader
        self._kinds: dict[int, str] = {}  # ... -> ros1 topic or events
        self.notes: list[str] = []
        self.undecodable = 0
        for node, config in chains:
            names = tuple(spec.name for spec in config.filters)
            if self._filters.setdefault(node, names) != names:
                raise ScanbatchError(
                    f"--replay-params: two chains take the changes of node {node}, with other filters; "
                    "give each scan topic its own --node TOPIC=NODE"
                )
            for index, name in enumerate(names):
                queue = self._queues.setdefault((node, index), ParamQueue())
                self._ros1.setdefault(f"{node}/{name}/parameter_updates", _Ros1Topic(queue))

    @property
    def topics(self) -> frozenset[str]:
        return frozenset([*self._ros1, PARAMETER_EVENTS])

    def queues_for(self, node: str, config: ChainConfig) -> dict[str, ParamQueue]:
        """A chain's queues by filter name (for ``FilterChain.follow``)."""
        return {spec.name: self._queues[(node, i)] for i, spec in enumerate(config.filters)}

    def watch(self, connection: Connection) -> bool:
        """Whether the connection carries recorded parameter changes for these chains (its reader decided once)."""
        name = ros2_name(connection.msgtype)
        if connection.topic in self._ros1 and name == _CONFIG:
            kind = connection.topic
        elif connection.topic == PARAMETER_EVENTS and name == _EVENT:
            kind = PARAMETER_EVENTS
        else:
            return False
        self.readers[connection.id] = MessageReader(connection)
        self._kinds[connection.id] = kind
        return True

    def add(self, message: RawMessage) -> None:
        reader = self.readers[message.connection.id]
        try:
            decoded = reader(message.data)
        except ValueError:
            self.undecodable += 1
            return
        kind = self._kinds[message.connection.id]
        if kind == PARAMETER_EVENTS:
            self._event(message.log_time, decoded)
        else:
            parts = ("bools", "ints", "strs", "doubles")
            values = {p.name: _plain(p.value) for part in parts for p in getattr(decoded, part)}
            self._ros1[kind].add(message.log_time, values)

    def _event(self, log_time: int, event: Any) -> None:
        node = "/" + str(event.node).strip("/")
        if node not in self._filters:
            return
        names = self._filters[node]
        calls: dict[int, dict[str, Any]] = {}
        for part, startup in (("new_parameters", True), ("changed_parameters", False)):
            for parameter in getattr(event, part):
                match = _NAME.search(parameter.name)
                kind = int(parameter.value.type)
                if match is None or kind not in _VALUE_FIELDS:
                    continue  # the node's own parameters, a filter's name or type; a parameter not set
                number, name = int(match.group(1)), match.group(2)
                if not 1 <= number <= len(names):
                    note = f"{PARAMETER_EVENTS}: {node} sets {parameter.name}, but its chain has {len(names)} filters"
                    if note not in self.notes:
                        self.notes.append(note)
                    continue
                value = _plain(getattr(parameter.value, _VALUE_FIELDS[kind]))
                queue = self._queues[(node, number - 1)]
                if startup:
                    queue.startup = {**(queue.startup or {}), name: value}
                    queue.startup_ns = log_time if queue.startup_ns is None else queue.startup_ns
                else:
                    calls.setdefault(number - 1, {})[name] = value
        for index, values in calls.items():
            self._queues[(node, index)].add(ParamCall(log_time, values, values))

    def check(self, seen: Mapping[str, Connection]) -> list[str]:
        """After the recording: a note when it held nothing to replay for a chain, naming what it has."""
        notes = list(self.notes)
        if self.undecodable:
            notes.append(f"--replay-params: {self.undecodable} parameter messages did not decode; skipped")
        if any(q.calls or q.startup is not None for q in self._queues.values()):
            return notes
        updates = sorted(t for t in seen if t.endswith("/parameter_updates"))
        nodes = ", ".join(sorted(self._filters))
        if updates:
            hint = f"; it has {', '.join(updates[:5])}{' ...' if len(updates) > 5 else ''} (give --node)"
        elif PARAMETER_EVENTS in seen:
            hint = f"; its {PARAMETER_EVENTS} hold no change of these nodes' filters (give --node)"
        else:
            hint = f" (no */parameter_updates topic and no {PARAMETER_EVENTS})"
        notes.append(f"--replay-params: the recording holds no parameter changes of {nodes}{hint}")
        return notes


def _plain(value: Any) -> Any:
    """A decoded value as a plain Python one (numpy scalars and arrays from rosbags as numbers and lists)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return value
