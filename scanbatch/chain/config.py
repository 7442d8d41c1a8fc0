"""laser_filters chain YAML (ROS1 and ROS 2 layouts) -> FilterSpecs, with file:line for every error.

ROS1: ``scan_filter_chain:`` (or any single top-level key, or a bare list) holding ``[{name, type,
params}]``. ROS 2: ``<node>: {ros__parameters: {filter1: {name, type, params}, filter2: ...}}``, read
as ROS 2 reads it: filter1, filter2, ... up to the first missing number. Where the chain sits (node
names, namespaces, wildcards, ``--node``) is ``layout``'s job; scanbatch.filters.spec makes its entries
FilterSpecs, and scanbatch.chain.switches reads their ``active`` and ``when`` keys. The layout fixes the
flavour (``ros1`` behaves as Noetic, ``ros2`` as the newest ROS 2 release) unless the caller overrides it.
Where ROS reads the file otherwise than it seems to say, a warning is kept on the ChainConfig (see
scanbatch.filters.notes).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from scanbatch.bounded_yaml import BoundedLoader, read_text
from scanbatch.chain.layout import MarkedDict, locate
from scanbatch.chain.switches import SWITCH_KEYS, Switch, Window, parse_switch
from scanbatch.errors import ScanbatchError
from scanbatch.filters.notes import collected, warn
from scanbatch.filters.spec import FilterSpec, parse_filter_list
from scanbatch.flavour import Flavour, flavour_of

MAX_CHAIN_BYTES = 1 << 20  # a laser_filters chain is a few kilobytes; PyYAML takes ~15 s and 110 MB per MiB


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
class ChainConfig:
    source: str
    flavour: Flavour
    filters: tuple[FilterSpec, ...]
    warnings: tuple[str, ...] = ()  # where ROS reads the file otherwise than it seems to say (see notes)
    node: str | None = None  # the node whose chain this is ('/robot1/laser_filter'), None for a bare chain
    switches: Mapping[str, Switch] = field(default_factory=dict)  # filter name -> its active windows and when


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
        specs = parse_filter_list(located.filters, source, "chain", SWITCH_KEYS)
        _refuse_duplicate_names(specs)
        if not specs:
            warn(f"{source}: the chain holds no filter: every scan would be written unchanged")
        switches = {s.name: switch for s in specs if (switch := parse_switch(s, located.flavour)) is not None}
    release = flavour_of(flavour) if flavour else located.flavour
    return ChainConfig(source, release, specs, tuple(notes), located.node, switches)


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


def with_active(config: ChainConfig, windows: Mapping[str, tuple[Window, ...]]) -> ChainConfig:
    """``config`` with the windows of the named filters replaced (``--active``); their ``when`` stays."""
    names = {spec.name for spec in config.filters}
    switches = dict(config.switches)
    for name, spans in windows.items():
        if name in names:
            old = switches.get(name, Switch())
            switches[name] = replace(old, windows=spans, overridden=True)
    return replace(config, switches=switches)


def check_active(configs: Collection[ChainConfig], windows: Mapping[str, tuple[Window, ...]]) -> None:
    """Refuse an ``--active NAME`` that names no filter of any chain."""
    names = {spec.name for config in configs for spec in config.filters}
    if unknown := sorted(set(windows) - names):
        close = difflib.get_close_matches(unknown[0], sorted(names), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScanbatchError(
            f"--active {unknown[0]}: no filter of that name in the chain{hint} ({', '.join(map(repr, sorted(names)))})"
        )
