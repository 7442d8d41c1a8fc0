"""YAML loading that a hostile file cannot blow up: chain files and ROS 2 bags' metadata.yaml.

PyYAML's SafeLoader builds an alias as a reference to its anchor's node, so a 1 KB "billion laughs"
file loads quickly and then explodes in whatever walks it (a parameter check printing the value, a
writer dumping ``custom_data``). ``BoundedLoader`` counts what the aliases expand to while composing and
refuses a document whose aliases add more than ``MAX_ALIAS_NODES`` nodes (ROS 2's parameter parser
refuses aliases altogether; ROS1's rosparam takes them, and chain files use them for shared blocks of
parameters, which stay far below the limit). It also refuses what PyYAML would fail on deep inside
Python: nesting deeper than ``MAX_DEPTH`` (the composer recurses), a list or mapping used as a key, and
an integer too long for Python to read.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from yaml.events import AliasEvent, CollectionStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

MAX_ALIAS_NODES = 10_000
MAX_DEPTH = 100


class YamlBoundError(yaml.YAMLError):
    """A document beyond the loader's bounds (its line is in the message)."""


class BoundedLoader(yaml.SafeLoader):
    """SafeLoader with bounds on alias expansion, nesting depth, key kinds and integer length."""

    def __init__(self, stream: str | bytes) -> None:
        super().__init__(stream)
        self._expanded = 0  # nodes the aliases of this document add
        self._depth = 0
        self._sizes: dict[int, int] = {}  # id(node) -> nodes in it, its aliases expanded
        self._open: set[str] = set()  # anchors of the collections being composed

    def compose_node(self, parent: Node | None, index: int) -> Node | None:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            line = event.start_mark.line + 1 if event.start_mark is not None else 0
            if event.anchor in self._open:
                raise YamlBoundError(f"line {line}: an alias refers to a value that holds it (a recursive value)")
            anchored = self.anchors.get(event.anchor)
            if anchored is not None:
                self._expanded += self._size(anchored)
                if self._expanded > MAX_ALIAS_NODES:
                    raise YamlBoundError(
                        f"line {line}: its aliases expand to more than {MAX_ALIAS_NODES} values (a 'billion "
                        "laughs' file?); write the values out instead"
                    )
        anchor = event.anchor if isinstance(event, CollectionStartEvent) else None
        if anchor is not None:
            self._open.add(anchor)  # its node is being composed: an alias to it now would be recursive
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise YamlBoundError(f"line {event.start_mark.line + 1}: nested more than {MAX_DEPTH} levels deep")
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
            self._open.discard(anchor)
        if isinstance(node, MappingNode):
            for key, _ in node.value:
                if not isinstance(key, ScalarNode):
                    kind = "list" if isinstance(key, SequenceNode) else "mapping"
                    raise YamlBoundError(f"line {key.start_mark.line + 1}: a {kind} used as a key")
        return node

    def _size(self, node: Node) -> int:
        """Nodes in a complete ``node`` with its aliases expanded (memoised: each node is counted once)."""
        known = self._sizes.get(id(node))
        if known is not None:
            return known
        size = 1
        if isinstance(node, SequenceNode):
            size += sum(self._size(child) for child in node.value)
        elif isinstance(node, MappingNode):
            size += sum(self._size(k) + self._size(v) for k, v in node.value)
        size = min(size, MAX_ALIAS_NODES + 1)  # no need to count further
        self._sizes[id(node)] = size
        return size

    def construct_yaml_int(self, node: ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:
            raise YamlBoundError(
                f"line {node.start_mark.line + 1}: an integer of {len(node.value)} digits, too long to read"
            ) from None


BoundedLoader.add_constructor("tag:yaml.org,2002:int", BoundedLoader.construct_yaml_int)


def load(text: str) -> object:
    """Parse one YAML document within the bounds (raises yaml.YAMLError, YamlBoundError included)."""
    return yaml.load(text, Loader=BoundedLoader)


def read_text(path: Path, limit: int) -> str:
    """A text file of at most ``limit`` bytes, read without reading more (a device or a pipe may not end);
    ValueError if it is larger."""
    with path.open("rb") as stream:
        data = stream.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit // (1 << 20)} MiB")
    return data.decode("utf-8")
