"""One filter of a chain as its file gives it (FilterSpec), and the list of them ros/filters reads.

A chain, and a nested chain in a filter's parameters (LaserArrayFilter's), is a ROS1 list of ``{name, type,
params, enabled}`` entries or a ROS 2 ``{filter1: entry, filter2: ...}`` mapping, read as ROS 2 reads it:
filter1, filter2, ... up to the first missing number (a chain may allow more keys in an entry: they are kept,
raw, in ``FilterSpec.extra`` for it to read). The entries come from a YAML loader that marks lines
(a mapping's ``line`` and ``key_lines``, a sequence's ``line``: see scanbatch.chain.config), so that every
error names its line; where the chain sits in a file (nodes, ``ros__parameters``) is scanbatch.chain's job.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.filters.notes import warn

FILTER_KEY = re.compile(r"^filter(\d+)$")  # a ROS 2 chain's entries: filter1, filter2, ...
_ENTRY_KEYS = ("name", "type", "params", "enabled")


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
    extra: dict[str, Any] = field(default_factory=dict)  # the entry's keys its chain allows beyond these, raw
    extra_lines: dict[str, int] = field(default_factory=dict)

    def where(self, param: str | None = None) -> str:
        line = self.param_lines.get(param, self.line) if param else self.line
        return f"{self.source}:{line}"


def parse_filter_list(filters: Any, source: str, what: str, extra_keys: tuple[str, ...] = ()) -> tuple[FilterSpec, ...]:
    """A chain as a ROS1 list of entries or a ROS 2 ``{filterN: entry}`` mapping (read as ROS 2 reads it);
    ``extra_keys`` are the entry keys beyond name, type, params and enabled that the caller reads itself."""
    if filters is None:
        return ()
    if isinstance(filters, dict):
        entries = [filters[key] for key in _numbered(filters, source, what)]
    elif isinstance(filters, list):
        entries = filters
    else:
        line = getattr(filters, "line", 0)
        raise ScanbatchError(f"{source}:{line}: {what} must be a list of filters, not {type(filters).__name__}")
    return tuple(_filter_spec(entry, source, what, extra_keys) for entry in entries)


def _numbered(filters: dict, source: str, what: str) -> list[Any]:
    """The keys ROS 2's load_chain_config reads: filter1, filter2, ... up to the first missing number.

    Every other filterN is ignored by ROS 2 (filter0, filter01, any after a gap): each gets a warning.
    """
    for key in filters:
        if not FILTER_KEY.match(str(key)):
            where = _where(source, line_of(filters, key))
            raise ScanbatchError(f"{where}: {what}: unexpected key {key!r} (want filter1, filter2, ...)")
    read: list[str] = []
    while f"filter{len(read) + 1}" in filters:
        read.append(f"filter{len(read) + 1}")
    missing = f"filter{len(read) + 1}"
    for key in sorted(set(filters) - set(read), key=lambda k: (_number(k), str(k))):
        number = _number(key)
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


def _number(key: Any) -> int:
    """N of a key ``filterN`` (checked to be one)."""
    match = FILTER_KEY.match(str(key))
    assert match is not None
    return int(match.group(1))


def _where(source: str, line: int) -> str:
    """file:line, or 'line N' inside a nested chain (whose file its filter names)."""
    return f"{source}:{line}" if source else f"line {line}"


def _filter_spec(entry: Any, source: str, what: str, extra_keys: tuple[str, ...]) -> FilterSpec:
    if not isinstance(entry, dict):
        raise ScanbatchError(f"{source}: {what}: each filter is a mapping with name, type and params")
    line = getattr(entry, "line", 0)
    known = (*_ENTRY_KEYS, *extra_keys)
    for key in entry:
        if key not in known:
            raise ScanbatchError(
                f"{source}:{line_of(entry, key)}: unexpected key {key!r} in a filter (a filter has {', '.join(known)})"
            )
    for key in ("name", "type"):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise ScanbatchError(f"{source}:{line}: every filter needs a {key} (a string)")
    params = entry.get("params")
    if params is None:
        params = {}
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
        extra={key: entry[key] for key in extra_keys if key in entry},
        extra_lines={key: line_of(entry, key) for key in extra_keys if key in entry},
    )


def line_of(mapping: Any, key: Any) -> int:
    """The line of ``key`` in a line-marked mapping (or of the mapping itself; 0 when unmarked)."""
    return getattr(mapping, "key_lines", {}).get(key, getattr(mapping, "line", 0))
