"""The effective parameters of a configured chain, behind ``scanbatch check``: per filter every parameter
its release has, the value it runs with, and whether that is the default; and when it runs (its windows and
condition)."""

from __future__ import annotations

import math
from typing import Any

import yaml

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.switches import Bound, Switch
from scanbatch.filters.base import ScanFilter
from scanbatch.filters.catalog import RELEASES, plain
from scanbatch.filters.params import default_of, parameters
from scanbatch.filters.spec import FilterSpec
from scanbatch.flavour import ROS1, ROS2, Flavour


def chain_parameters(chain: FilterChain) -> list[dict[str, Any]]:
    """Per filter of the chain (disabled ones too) every parameter its release has: the value it runs with,
    whether that is the default, and the other release's default where it differs."""
    out = []
    for spec, filt, stats in zip(chain.config.filters, chain.filters, chain.stats):
        params = [_effective(spec, filt, field, chain.flavour) for field in parameters(type(filt.params))]
        entry: dict[str, Any] = {"name": spec.name, "type": spec.type, "enabled": stats.enabled}
        switch = chain.switch_of(spec.name)
        if switch is not None:
            entry.update(switch_dict(switch))
        entry["parameters"] = [p for p in params if p is not None]
        out.append(entry)
    return out


def switch_dict(switch: Switch) -> dict[str, Any]:
    """A filter's windows (``active``: from/to in seconds after the first message, from_time/to_time since the
    epoch, to None for the end) and condition (``when``) as plain data."""
    out: dict[str, Any] = {}
    if switch.windows is not None:
        windows = []
        for window in switch.windows:
            bounds: dict[str, float | None] = {}
            for key, bound in (("from", window.start), ("to", window.end)):
                if bound is not None:
                    bounds[f"{key}_time" if bound.absolute else key] = _seconds(bound)
                else:
                    bounds[key] = None
            windows.append(bounds)
        out["active"] = windows
    if switch.condition is not None:
        condition = switch.condition
        test = condition.test
        when: dict[str, Any] = {"topic": condition.topic, "field": ".".join(condition.path)}
        if test.kind == "equals":
            when["equals"] = test.values[0]
        elif test.kind == "in":
            when["in"] = list(test.values)
        else:
            when.update({k: v for k, v in (("above", test.above), ("below", test.below)) if v is not None})
        out["when"] = when
    return out


def _seconds(bound: Bound) -> float:
    return bound.ns / 1e9


def _effective(spec: FilterSpec, filt: ScanFilter, field: Any, flavour: Flavour) -> dict[str, Any] | None:
    if flavour not in field.metadata["flavours"]:
        return None
    given = field.name in spec.params
    value = getattr(filt.params, field.name)
    if not _scalar(value):  # a polygon, mask or nested chain: as the file gives it (or its default)
        value = spec.params[field.name] if given else default_of(field, flavour)
    entry = {"name": field.name, "value": plain(_undecorated(value)), "default": not given}
    other: Flavour = ROS1 if flavour == ROS2 else ROS2
    theirs = default_of(field, other)
    if not given and other in field.metadata["flavours"] and not _same(theirs, value):
        entry["other_default"] = {other: plain(theirs)}
    return entry


def parameters_text(chain: FilterChain) -> str:
    """``chain_parameters`` as indented lines: ``name: value``, marked where it is the release's default."""
    lines = []
    for entry in chain_parameters(chain):
        lines.append(f"  {entry['name']}: {entry['type']}{'' if entry['enabled'] else ' (disabled)'}")
        switch = chain.switch_of(entry["name"])
        if switch is not None and switch.windows is not None:
            by = "  (--active)" if switch.overridden else ""
            lines.append(f"    active: {', '.join(w.text() for w in switch.windows)}{by}")
        if switch is not None and switch.condition is not None:
            lines.append(f"    when: {switch.condition.text()}")
        for p in entry["parameters"]:
            note = ""
            if p["default"]:
                other = next(iter(p.get("other_default", {}).items()), None)
                theirs = "" if other is None else f"; {RELEASES[other[0]]}'s is {_text(other[1])}"
                note = f"  (default{theirs})"
            lines.append(f"    {p['name']}: {_text(p['value'])}{note}")
    return "\n".join(lines)


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _undecorated(value: Any) -> Any:
    """YAML's line-marked mappings and lists as plain ones."""
    if isinstance(value, dict):
        return {k: _undecorated(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_undecorated(v) for v in value]
    return value


def _text(value: Any) -> str:
    """A value as YAML writes it on one line (.nan, .inf, true, ~, {laser: [1.0, 2.0]})."""
    if value == "required":
        return "required"
    if isinstance(value, str) and value in (".nan", ".inf", "-.inf"):
        return value
    return yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip().removesuffix("\n...").strip()
