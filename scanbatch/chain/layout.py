"""Where the chain sits in a parameter file, as ROS finds it, and which node's chain ``--node`` picks.

ROS 2 (rcl's YAML parser): a node entry is a path of keys ending in ``ros__parameters``: ``node:``,
``/ns/node:``, nested ``ns: node:``, or a wildcard (``/**``, ``/ns/*``). A node takes the parameters of
every entry whose name matches its own, later entries overriding earlier ones, and ``a.b: v`` is
``a: {b: v}``. ROS1 (rosparam): the chain is the list under ``scan_filter_chain`` in the node's private
namespace: at the top of the file (loaded inside the node's ``<node>`` tag) or under the node's name
(``/ns/node:``, ``ns: node:``); a bare list or any single top-level key also loads (``rosparam load FILE
NS``). With chains for several nodes in one file, ``node`` names the one wanted.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.filters.spec import FILTER_KEY, line_of
from scanbatch.flavour import ROS1, ROS2, Flavour

ROS1_CHAIN_KEYS = ("scan_filter_chain", "cloud_filter_chain")
PARAMETERS = "ros__parameters"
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


class MarkedDict(dict):
    """A YAML mapping that remembers its line and the line of each key."""

    def __init__(self, items: Any = (), line: int = 0, key_lines: dict[Any, int] | None = None) -> None:
        super().__init__(items)
        self.line = line
        self.key_lines = key_lines if key_lines is not None else {}


@dataclass(frozen=True)
class Located:
    """The chain found in a file: its flavour, the list (ROS1) or ``{filterN: ...}`` mapping, and its node."""

    flavour: Flavour
    filters: Any
    node: str | None = None  # the node's full name ('/robot1/laser_filter'), None when under no node name


@dataclass(frozen=True)
class _Entry:
    tokens: tuple[str, ...]  # the node name's parts: ('robot1', 'laser_filter'), ('**',)
    body: Any  # ROS 2: its ros__parameters (dotted keys expanded); ROS1: the chain
    line: int

    @property
    def name(self) -> str:
        return "/" + "/".join(self.tokens)

    @property
    def wildcard(self) -> bool:
        return any("*" in token for token in self.tokens)


def locate(document: Any, source: str, node: str | None = None) -> Located:
    """Find the chain in a parsed YAML document, as the ROS release its layout implies reads it."""
    if document is None:
        return Located(ROS1, [])
    if isinstance(document, list):
        return Located(ROS1, document)
    if not isinstance(document, dict):
        raise ScanbatchError(f"{source}: a chain file holds a mapping or a list, not {type(document).__name__}")
    entries = _ros2_entries(document, (), source)
    if entries:
        return _ros2(entries, source, node)
    return _ros1(document, source, node)


def _tokens(name: Any) -> tuple[str, ...]:
    return tuple(part for part in str(name).split("/") if part)


# -- ROS 2 -----------------------------------------------------------------------------------------------


def _ros2_entries(mapping: dict, prefix: tuple[str, ...], source: str) -> list[_Entry]:
    """Every node entry under ``mapping`` (namespaces are the keys above ``ros__parameters``), in file order."""
    entries = []
    for key, value in mapping.items():
        if key == PARAMETERS or not isinstance(value, dict):
            continue
        tokens = prefix + _tokens(key)
        if PARAMETERS in value:
            params = value[PARAMETERS]
            line = line_of(value, PARAMETERS)
            if params is None:
                params = MarkedDict(line=line)
            if not isinstance(params, dict):
                raise ScanbatchError(f"{source}:{line}: ros__parameters of {'/'.join(tokens)} is not a mapping")
            entries.append(_Entry(tokens, _undotted(params), line_of(mapping, key)))
        entries += _ros2_entries(value, tokens, source)
    return entries


def _holds_chain(entry: _Entry) -> bool:
    return any(FILTER_KEY.match(str(key)) for key in entry.body)


def _ros2(entries: list[_Entry], source: str, node: str | None) -> Located:
    if node is not None:
        target = _ros2_node(entries, source, node)
    else:  # the one node entry holding a chain (wildcards, which serve every node, only when no node has one)
        holding = [e for e in entries if _holds_chain(e)]
        holders = _distinct(e for e in holding if not e.wildcard) or _distinct(holding)
        if len(holders) > 1:
            raise _ambiguous(source, holders)
        if not holders and len(_distinct(entries)) > 1:
            names = ", ".join(map(repr, _distinct(entries)))
            raise ScanbatchError(f"{source}: no node's ros__parameters holds filter1, filter2, ... ({names})")
        target = next(e.tokens for e in entries if not holders or e.name == holders[0])
    if any("*" in token for token in target):  # a wildcard entry chosen as such: only entries of that name
        parts = [e for e in entries if e.tokens == target]
    else:
        parts = [e for e in entries if e.tokens == target or (e.wildcard and _glob_matches(e.tokens, target))]
    params = parts[0].body if len(parts) == 1 else _merged([e.body for e in parts])
    for key in params:
        if not FILTER_KEY.match(str(key)) and key not in NODE_PARAMETERS:
            where = f"{source}:{line_of(params, key)}"
            raise ScanbatchError(f"{where}: unexpected key {key!r} in ros__parameters (want filter1, filter2, ...)")
    chain = MarkedDict({k: v for k, v in params.items() if FILTER_KEY.match(str(k))}, params.line, params.key_lines)
    return Located(ROS2, chain, "/" + "/".join(target))


def _ros2_node(entries: list[_Entry], source: str, node: str) -> tuple[str, ...]:
    """The full name of the node ``--node`` names: an entry whose name ends with it, or the name itself."""
    wanted = _tokens(node)
    if not wanted:
        raise ScanbatchError(f"--node {node!r}: give a node name, e.g. scan_to_scan_filter_chain")
    named = _distinct(e for e in entries if not e.wildcard and e.tokens[-len(wanted) :] == wanted)
    if len(named) > 1:
        raise _ambiguous(source, named, f"--node {node} matches")
    if named:
        return next(e.tokens for e in entries if e.name == named[0])
    if any(e.wildcard and _holds_chain(e) and _glob_matches(e.tokens, wanted) for e in entries):
        return wanted
    raise ScanbatchError(f"{source}: no entry for node {node} (it has {', '.join(map(repr, _distinct(entries)))})")


def _glob_matches(pattern: tuple[str, ...], tokens: tuple[str, ...]) -> bool:
    """rcl's node-name wildcards: ``*`` is any one name part (or its characters), ``**`` any run of parts."""
    regex = "".join("(/[^/]+)*" if p == "**" else "/" + re.escape(p).replace(r"\*", "[^/]*") for p in pattern)
    return re.fullmatch(regex, "/" + "/".join(tokens)) is not None


def _undotted(mapping: Any) -> Any:
    """``a.b: v`` as ``a: {b: v}`` throughout (ROS 2 parameter names join nested keys with dots)."""
    if not isinstance(mapping, dict):
        return mapping
    result = MarkedDict(line=getattr(mapping, "line", 0))
    for key, value in mapping.items():
        line = line_of(mapping, key)
        head, *rest = key.split(".") if isinstance(key, str) else (key,)
        value = _undotted(value)
        for part in reversed(rest):
            value = MarkedDict({part: value}, line, {part: line})
        if isinstance(value, dict) and isinstance(result.get(head), dict):
            _overlay(result[head], value)
        else:
            result[head] = value
            result.key_lines[head] = line
    return result


def _merged(bodies: list[dict]) -> MarkedDict:
    """Several entries' parameters as one node sees them: a later entry's values override an earlier one's."""
    result = MarkedDict(line=getattr(bodies[-1], "line", 0))
    for body in bodies:
        _overlay(result, body)
    return result


def _overlay(into: MarkedDict, part: dict) -> None:
    for key, value in part.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _overlay(into[key], value)
        else:
            into[key] = _copy(value)
        into.key_lines[key] = line_of(part, key)


def _copy(value: Any) -> Any:
    if not isinstance(value, dict):
        return value
    lines = dict(getattr(value, "key_lines", {}))
    return MarkedDict({k: _copy(v) for k, v in value.items()}, getattr(value, "line", 0), lines)


# -- ROS1 ------------------------------------------------------------------------------------------------


def _ros1_holders(mapping: dict, prefix: tuple[str, ...]) -> list[_Entry]:
    """Every ``scan_filter_chain`` (or ``cloud_filter_chain``) at the top or under node names, in file order."""
    holders = []
    key = next((k for k in ROS1_CHAIN_KEYS if k in mapping), None)
    if key is not None:
        holders.append(_Entry(prefix, mapping[key], line_of(mapping, key)))
    for name, value in mapping.items():
        if name not in ROS1_CHAIN_KEYS and isinstance(value, dict):
            holders += _ros1_holders(value, prefix + _tokens(name))
    return holders


def _ros1(document: dict, source: str, node: str | None) -> Located:
    holders = _ros1_holders(document, ())
    if not holders:  # the chain under a key of its own, as laser_filters' tests configure("intensity_filter_chain")
        candidates = [k for k in document if k not in NODE_PARAMETERS]
        if node is not None and node.strip("/") in candidates:
            return Located(ROS1, document[node.strip("/")])
        if len(candidates) == 1:  # under no node name: any node's
            return Located(ROS1, document[candidates[0]])
        raise ScanbatchError(
            f"{source}: cannot tell which key holds the chain ({', '.join(map(repr, candidates))}); "
            "name it scan_filter_chain, or choose one with --node"
        )
    if node is not None:
        wanted = _tokens(node)
        named = [h for h in holders if h.tokens and h.tokens[-len(wanted) :] == wanted]
        if len(named) > 1:
            raise _ambiguous(source, _distinct(named), f"--node {node} matches")
        top = [h for h in holders if not h.tokens]  # loaded in the node's own namespace: any node's
        if not named and not top:
            names = ", ".join(map(repr, _distinct(holders)))
            raise ScanbatchError(f"{source}: no chain for node {node} (it has chains for {names})")
        chosen = (named or top)[0]
    else:
        if len(holders) > 1:
            raise _ambiguous(source, _distinct(holders))
        chosen = holders[0]
    return Located(ROS1, chosen.body, chosen.name if chosen.tokens else None)


def _distinct(entries: Any) -> list[str]:
    return list(dict.fromkeys(e.name if e.tokens else "(top level)" for e in entries))


def _ambiguous(source: str, names: list[str], what: str = "") -> ScanbatchError:
    lead = f"{what} several nodes" if what else "chains for several nodes"
    return ScanbatchError(f"{source}: {lead} ({', '.join(names)}); choose one with --node")
