"""laser_filters chain YAML (ROS1 and ROS 2 layouts) -> FilterSpecs, with file:line for every error.

ROS1: ``scan_filter_chain:`` (or any single top-level key, or a bare list) holding ``[{name, type,
params}]``. ROS 2: ``<node>: {ros__parameters: {filter1: {name, type, params}, filter2: ...}}``,
ordered by the number. The layout fixes the flavour (``ros1`` behaves as Noetic, ``ros2`` as the
newest ROS 2 release) unless the caller overrides it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from scanbatch.bounded_yaml import BoundedLoader, read_text
from scanbatch.errors import ScanbatchError

MAX_CHAIN_BYTES = 1 << 20  # a laser_filters chain is a few kilobytes; PyYAML takes ~15 s and 110 MB per MiB
ROS1, ROS2 = "ros1", "ros2"
FLAVOURS = (ROS1, ROS2)
ROS1_CHAIN_KEYS = ("scan_filter_chain", "cloud_filter_chain")
# Parameters of the laser_filters nodes themselves that chain files carry beside the chain.
NODE_PARAMETERS = frozenset(
    {
        "tf_message_filter_target_frame",
        "tf_message_filter_tolerance",
        "target_frame",
        "high_fidelity",
        "incident_angle_correction",
        "use_sim_time",
    }
)
_FILTER_KEY = re.compile(r"^filter(\d+)$")
_ENTRY_KEYS = ("name", "type", "params", "enabled")


class MarkedDict(dict):
    """A YAML mapping that remembers its line and the line of each key."""

    def __init__(self, items: Any = (), line: int = 0, key_lines: dict[Any, int] | None = None) -> None:
        super().__init__(items)
        self.line = line
        self.key_lines = key_lines if key_lines is not None else {}


class MarkedList(list):
    """A YAML sequence that remembers its line."""

    line = 0


class _Loader(BoundedLoader):
    """SafeLoader (within scanbatch.bounded_yaml's bounds) that marks lines, refuses duplicate keys and reads
    ``1e-3`` as a float (YAML 1.2)."""


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> MarkedDict:
    loader.flatten_mapping(node)
    result = MarkedDict(line=node.start_mark.line + 1)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in result:
            raise ScanbatchError(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
        result[key] = loader.construct_object(value_node, deep=True)
        result.key_lines[key] = key_node.start_mark.line + 1
    return result


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> MarkedList:
    result = MarkedList(loader.construct_object(child, deep=True) for child in node.value)
    result.line = node.start_mark.line + 1
    return result


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass(frozen=True)
class FilterSpec:
    """One filter of a chain, as the YAML gives it (its parameters not yet validated)."""

    name: str
    type: str
    params: dict[str, Any]
    enabled: bool
    source: str  # the chain file
    line: int
    param_lines: dict[str, int] = field(default_factory=dict)

    def where(self, param: str | None = None) -> str:
        line = self.param_lines.get(param, self.line) if param else self.line
        return f"{self.source}:{line}"


@dataclass(frozen=True)
class ChainConfig:
    source: str
    flavour: str
    filters: tuple[FilterSpec, ...]


def load_yaml(text: str, source: str) -> Any:
    """Parse YAML with line marks; syntax errors name the file, line and column."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        raise ScanbatchError(f"{where}: YAML syntax error: {err.problem or err.context}") from None
    except yaml.YAMLError as err:
        raise ScanbatchError(f"{source}: YAML error: {err}") from None
    except ScanbatchError as err:
        raise ScanbatchError(f"{source}:{str(err).removeprefix('line ')}") from None


def load_chain(path: str | Path, flavour: str | None = None) -> ChainConfig:
    """Read a chain file; ``flavour`` overrides the one its layout implies."""
    path = Path(path)
    try:
        text = read_text(path, MAX_CHAIN_BYTES)
    except FileNotFoundError:
        raise ScanbatchError(f"{path}: chain file not found") from None
    except (OSError, ValueError) as err:
        raise ScanbatchError(f"{path}: cannot read chain file: {err}") from None
    return parse_chain(text, str(path), flavour)


def parse_chain(text: str, source: str, flavour: str | None = None) -> ChainConfig:
    document = load_yaml(text, source)
    detected, filters = _chain_of(document, source)
    chosen = flavour or detected
    specs = parse_filter_list(filters, source, "chain")
    _refuse_duplicate_names(specs)
    return ChainConfig(source, chosen, specs)


def _refuse_duplicate_names(specs: tuple[FilterSpec, ...]) -> None:
    """ros/filters' FilterChain refuses two filters of one name (and --disable NAME would hit both)."""
    seen: dict[str, FilterSpec] = {}
    for spec in specs:
        if spec.name in seen:
            raise ScanbatchError(
                f"{spec.where()}: a filter named {spec.name!r} already exists in the chain (line "
                f"{seen[spec.name].line}); names must be unique"
            )
        seen[spec.name] = spec


def _chain_of(document: Any, source: str) -> tuple[str, Any]:
    """Find the chain in a document: (flavour, list or filterN mapping)."""
    if document is None:
        return ROS1, []
    if isinstance(document, list):
        return ROS1, document
    if not isinstance(document, dict):
        raise ScanbatchError(f"{source}: a chain file holds a mapping or a list, not {type(document).__name__}")
    nodes = {k: v for k, v in document.items() if isinstance(v, dict) and "ros__parameters" in v}
    nodes = MarkedDict(nodes, getattr(document, "line", 0), getattr(document, "key_lines", {}))
    if nodes:
        return ROS2, _ros2_chain(nodes, source)
    for key in ROS1_CHAIN_KEYS:
        if key in document:
            return ROS1, document[key]
    candidates = [k for k in document if k not in NODE_PARAMETERS]
    if len(candidates) == 1:
        return ROS1, document[candidates[0]]
    raise ScanbatchError(
        f"{source}: cannot tell which key holds the chain ({', '.join(map(repr, candidates))}); "
        "name it scan_filter_chain"
    )


def _ros2_chain(nodes: dict, source: str) -> dict:
    chains = {}
    for node, body in nodes.items():
        params = body["ros__parameters"]
        if params is None:
            params = MarkedDict()
        if not isinstance(params, dict):
            raise ScanbatchError(f"{source}:{_line_of(nodes, node)}: ros__parameters of {node} is not a mapping")
        if any(_FILTER_KEY.match(str(k)) for k in params) or len(nodes) == 1:
            chains[node] = params
    if len(chains) > 1:
        raise ScanbatchError(
            f"{source}: several nodes hold filter chains ({', '.join(map(repr, chains))}); keep one per file"
        )
    if not chains:
        raise ScanbatchError(
            f"{source}: no node's ros__parameters holds filter1, filter2, ... ({', '.join(map(repr, nodes))})"
        )
    params = next(iter(chains.values()))
    for key in params:
        if not _FILTER_KEY.match(str(key)) and key not in NODE_PARAMETERS:
            line = _line_of(params, key)
            raise ScanbatchError(
                f"{source}:{line}: unexpected key {key!r} in ros__parameters (want filter1, filter2, ...)"
            )
    chain = {k: v for k, v in params.items() if _FILTER_KEY.match(str(k))}
    return MarkedDict(chain, params.line, params.key_lines)


def parse_filter_list(filters: Any, source: str, what: str) -> tuple[FilterSpec, ...]:
    """A chain as a ROS1 list of entries or a ROS 2 ``{filterN: entry}`` mapping (ordered by N)."""
    if filters is None:
        return ()
    if isinstance(filters, dict):
        for key in filters:
            if not _FILTER_KEY.match(str(key)):
                line = _line_of(filters, key)
                raise ScanbatchError(f"{source}:{line}: {what}: unexpected key {key!r} (want filter1, filter2, ...)")
        ordered = sorted(filters, key=lambda k: int(_FILTER_KEY.match(str(k)).group(1)))
        entries = [filters[k] for k in ordered]
    elif isinstance(filters, list):
        entries = filters
    else:
        line = getattr(filters, "line", 0)
        raise ScanbatchError(f"{source}:{line}: {what} must be a list of filters, not {type(filters).__name__}")
    return tuple(_filter_spec(entry, source, what) for entry in entries)


def _filter_spec(entry: Any, source: str, what: str) -> FilterSpec:
    if not isinstance(entry, dict):
        raise ScanbatchError(f"{source}: {what}: each filter is a mapping with name, type and params")
    line = getattr(entry, "line", 0)
    for key in entry:
        if key not in _ENTRY_KEYS:
            raise ScanbatchError(
                f"{source}:{_line_of(entry, key)}: unexpected key {key!r} in a filter "
                f"(a filter has {', '.join(_ENTRY_KEYS)})"
            )
    for key in ("name", "type"):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise ScanbatchError(f"{source}:{line}: every filter needs a {key} (a string)")
    params = entry.get("params")
    if params is None:
        params = MarkedDict(line=line)
    if not isinstance(params, dict):
        raise ScanbatchError(f"{source}:{_line_of(entry, 'params')}: params of {entry['name']} must be a mapping")
    enabled = entry.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ScanbatchError(f"{source}:{_line_of(entry, 'enabled')}: enabled must be true or false")
    return FilterSpec(
        name=entry["name"],
        type=entry["type"],
        params=dict(params),
        enabled=enabled,
        source=source,
        line=line,
        param_lines=dict(getattr(params, "key_lines", {})),
    )


def _line_of(mapping: Any, key: Any) -> int:
    """The line of ``key`` in a marked mapping (or of the mapping itself)."""
    return getattr(mapping, "key_lines", {}).get(key, getattr(mapping, "line", 0))
