"""laser_filters chain YAML (ROS1 and ROS 2 layouts) -> FilterSpecs, with file:line for every error.

ROS1: ``scan_filter_chain:`` (or any single top-level key, or a bare list) holding ``[{name, type,
params}]``. ROS 2: ``<node>: {ros__parameters: {filter1: {name, type, params}, filter2: ...}}``, read
as ROS 2 reads it: filter1, filter2, ... up to the first missing number. Where the chain sits (node
names, namespaces, wildcards, ``--node``) is ``layout``'s job. The layout fixes the flavour (``ros1``
behaves as Noetic, ``ros2`` as the newest ROS 2 release) unless the caller overrides it. Where ROS
reads the file otherwise than it seems to say, a warning is kept on the ChainConfig (see ``notes``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from scanbatch.bounded_yaml import BoundedLoader, read_text
from scanbatch.chain.layout import FILTER_KEY, ROS1, ROS2, MarkedDict, line_of, locate
from scanbatch.chain.notes import collected, warn
from scanbatch.errors import ScanbatchError

MAX_CHAIN_BYTES = 1 << 20  # a laser_filters chain is a few kilobytes; PyYAML takes ~15 s and 110 MB per MiB
FLAVOURS = (ROS1, ROS2)
_ENTRY_KEYS = ("name", "type", "params", "enabled")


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


def _construct_float(loader: _Loader, node: yaml.ScalarNode) -> float:
    """``.nan`` as the C++ parsers read it, a positive quiet NaN (PyYAML's own is -inf/inf, the sign bit set)."""
    value = loader.construct_yaml_float(node)
    return math.nan if math.isnan(value) else value


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_Loader.add_constructor("tag:yaml.org,2002:float", _construct_float)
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
    warnings: tuple[str, ...] = ()  # where ROS reads the file otherwise than it seems to say (see notes)
    node: str | None = None  # the node whose chain this is ('/robot1/laser_filter'), None for a bare chain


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


def load_chain(path: str | Path, flavour: str | None = None, node: str | None = None) -> ChainConfig:
    """Read a chain file; ``flavour`` overrides the one its layout implies, ``node`` picks a node's chain."""
    path = Path(path)
    try:
        text = read_text(path, MAX_CHAIN_BYTES)
    except FileNotFoundError:
        raise ScanbatchError(f"{path}: chain file not found") from None
    except (OSError, ValueError) as err:
        raise ScanbatchError(f"{path}: cannot read chain file: {err}") from None
    return parse_chain(text, str(path), flavour, node)


def parse_chain(text: str, source: str, flavour: str | None = None, node: str | None = None) -> ChainConfig:
    with collected() as notes:
        located = locate(load_yaml(text, source), source, node)
        specs = parse_filter_list(located.filters, source, "chain")
        _refuse_duplicate_names(specs)
        if not specs:
            warn(f"{source}: the chain holds no filter: every scan would be written unchanged")
    return ChainConfig(source, flavour or located.flavour, specs, tuple(notes), located.node)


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


def parse_filter_list(filters: Any, source: str, what: str) -> tuple[FilterSpec, ...]:
    """A chain as a ROS1 list of entries or a ROS 2 ``{filterN: entry}`` mapping (read as ROS 2 reads it)."""
    if filters is None:
        return ()
    if isinstance(filters, dict):
        entries = [filters[key] for key in _numbered(filters, source, what)]
    elif isinstance(filters, list):
        entries = filters
    else:
        line = getattr(filters, "line", 0)
        raise ScanbatchError(f"{source}:{line}: {what} must be a list of filters, not {type(filters).__name__}")
    return tuple(_filter_spec(entry, source, what) for entry in entries)


def _numbered(filters: dict, source: str, what: str) -> list[Any]:
    """The keys ROS 2's load_chain_config reads: filter1, filter2, ... up to the first missing number.

    Every other filterN is ignored by ROS 2 (filter0, filter01, any after a gap): each gets a warning.
    """
    for key in filters:
        if not FILTER_KEY.match(str(key)):
            where = _where(source, line_of(filters, key))
            raise ScanbatchError(f"{where}: {what}: unexpected key {key!r} (want filter1, filter2, ...)")
    read = []
    while f"filter{len(read) + 1}" in filters:
        read.append(f"filter{len(read) + 1}")
    missing = f"filter{len(read) + 1}"
    for key in sorted(set(filters) - set(read), key=lambda k: (int(FILTER_KEY.match(str(k)).group(1)), str(k))):
        number = int(FILTER_KEY.match(str(key)).group(1))
        if number == 0:
            why = "ROS 2 numbers the filters from filter1"
        elif str(key) != f"filter{number}":
            why = f"ROS 2 reads filter{number}, not {key}"
        else:
            why = f"ROS 2 reads filter1, filter2, ... up to the first missing number, here {missing}"
        entry = filters[key]
        name = f" ({entry['name']})" if isinstance(entry, dict) and isinstance(entry.get("name"), str) else ""
        warn(f"{_where(source, line_of(filters, key))}: {key}{name} is ignored: {why}")
    return read


def _where(source: str, line: int) -> str:
    """file:line, or 'line N' inside a nested chain (whose file its filter names)."""
    return f"{source}:{line}" if source else f"line {line}"


def _filter_spec(entry: Any, source: str, what: str) -> FilterSpec:
    if not isinstance(entry, dict):
        raise ScanbatchError(f"{source}: {what}: each filter is a mapping with name, type and params")
    line = getattr(entry, "line", 0)
    for key in entry:
        if key not in _ENTRY_KEYS:
            raise ScanbatchError(
                f"{source}:{line_of(entry, key)}: unexpected key {key!r} in a filter "
                f"(a filter has {', '.join(_ENTRY_KEYS)})"
            )
    for key in ("name", "type"):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise ScanbatchError(f"{source}:{line}: every filter needs a {key} (a string)")
    params = entry.get("params")
    if params is None:
        params = MarkedDict(line=line)
    if not isinstance(params, dict):
        raise ScanbatchError(f"{source}:{line_of(entry, 'params')}: params of {entry['name']} must be a mapping")
    enabled = entry.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ScanbatchError(f"{source}:{line_of(entry, 'enabled')}: enabled must be true or false")
    return FilterSpec(
        name=entry["name"],
        type=entry["type"],
        params=dict(params),
        enabled=enabled,
        source=source,
        line=line,
        param_lines=dict(getattr(params, "key_lines", {})),
    )
