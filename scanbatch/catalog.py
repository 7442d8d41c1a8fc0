"""The filter catalogue behind ``scanbatch filters`` (every type, its parameters and its differences) and
the effective parameters of a configured chain behind ``scanbatch check``."""

from __future__ import annotations

import difflib
import inspect
import math
from typing import TYPE_CHECKING, Any

import yaml

from scanbatch.chain.config import FLAVOURS, ROS1, ROS2, FilterSpec
from scanbatch.chain.params import REQUIRED, default_of, field_type, parameters
from scanbatch.chain.registry import registered
from scanbatch.errors import ScanbatchError

if TYPE_CHECKING:
    from scanbatch.chain.chain import FilterChain
    from scanbatch.filters.base import ScanFilter

RELEASES = {ROS1: "Noetic", ROS2: "ROS 2"}


def _plain(value: Any) -> Any:
    """A default as JSON can hold it (NaN and inf as the strings YAML would write)."""
    if value is REQUIRED:
        return "required"
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return value


def catalog() -> list[dict[str, Any]]:
    entries = []
    for type_name, cls in registered().items():
        params = []
        for field in parameters(cls.Params):
            kind = field_type(field, cls.Params)
            meta = field.metadata
            params.append(
                {
                    "name": field.name,
                    "type": getattr(kind, "__name__", str(kind)),
                    "defaults": {flavour: _plain(default_of(field, flavour)) for flavour in FLAVOURS},
                    "releases": list(meta["flavours"]),
                    "minimum": meta["minimum"],
                    "maximum": meta["maximum"],
                    "doc": meta["doc"],
                }
            )
        entries.append(
            {
                "type": type_name,
                "purpose": inspect.getdoc(cls).splitlines()[0],
                "parameters": params,
                "differences": cls.differences,
                "stateful": cls.stateful,
            }
        )
    return entries


def catalog_text(entries: list[dict[str, Any]]) -> str:
    lines = []
    for entry in entries:
        lines += ["", entry["type"], f"  {entry['purpose']}"]
        for p in entry["parameters"]:
            ros1, ros2 = p["defaults"]["ros1"], p["defaults"]["ros2"]
            default = f"default {ros1}" if ros1 == ros2 else f"default {ros1} (ROS1), {ros2} (ROS 2)"
            only = "" if len(p["releases"]) == len(FLAVOURS) else f", {p['releases'][0]} only"
            span = ""
            if p["minimum"] is not None or p["maximum"] is not None:
                span = f", in [{p['minimum']}, {p['maximum']}]"
            lines.append(f"  - {p['name']} ({p['type']}, {default}{span}{only}): {p['doc']}")
        if entry["differences"]:
            lines.append(f"  Differences from the C++ package: {entry['differences']}")
    return "\n".join(lines).lstrip("\n")


def short_text(entries: list[dict[str, Any]]) -> str:
    """One line per filter type: its name and purpose."""
    width = max((len(e["type"]) for e in entries), default=0)
    lines = [f"{e['type']:<{width}}  {e['purpose']}" for e in entries]
    lines.append("(`scanbatch filters NAME` shows one filter: its parameters, defaults per release, differences)")
    return "\n".join(lines)


def find_entries(entries: list[dict[str, Any]], name: str) -> list[dict[str, Any]]:
    """The filters NAME means: its type with or without the package, else those it begins, else contains."""
    wanted = name.lower()

    def bare(entry: dict[str, Any]) -> str:
        return entry["type"].split("/")[-1].lower()

    for test in (
        lambda e: wanted in (e["type"].lower(), bare(e)),
        lambda e: e["type"].lower().startswith(wanted) or bare(e).startswith(wanted),
        lambda e: wanted in e["type"].lower(),
    ):
        if found := [e for e in entries if test(e)]:
            return found
    names = {e["type"].split("/")[-1]: e["type"] for e in entries}
    close = difflib.get_close_matches(name.split("/")[-1], names, n=1, cutoff=0.5)
    hint = f"; did you mean {names[close[0]]}?" if close else " (`scanbatch filters` lists them)"
    raise ScanbatchError(f"no filter type is called {name!r}{hint}")


# -- a configured chain's parameters (``scanbatch check``) ---------------------------------------------


def chain_parameters(chain: FilterChain) -> list[dict[str, Any]]:
    """Per filter of the chain (disabled ones too) every parameter its release has: the value it runs with,
    whether that is the default, and the other release's default where it differs."""
    out = []
    for spec, filt, stats in zip(chain.config.filters, chain.filters, chain.stats):
        params = [_effective(spec, filt, field, chain.flavour) for field in parameters(type(filt.params))]
        out.append(
            {
                "name": spec.name,
                "type": spec.type,
                "enabled": stats.enabled,
                "parameters": [p for p in params if p is not None],
            }
        )
    return out


def _effective(spec: FilterSpec, filt: ScanFilter, field: Any, flavour: str) -> dict[str, Any] | None:
    if flavour not in field.metadata["flavours"]:
        return None
    given = field.name in spec.params
    value = getattr(filt.params, field.name)
    if not _scalar(value):  # a polygon, mask or nested chain: as the file gives it (or its default)
        value = spec.params[field.name] if given else default_of(field, flavour)
    entry = {"name": field.name, "value": _plain(_undecorated(value)), "default": not given}
    other = ROS1 if flavour == ROS2 else ROS2
    theirs = default_of(field, other)
    if not given and other in field.metadata["flavours"] and not _same(theirs, value):
        entry["other_default"] = {other: _plain(theirs)}
    return entry


def parameters_text(chain: FilterChain) -> str:
    """``chain_parameters`` as indented lines: ``name: value``, marked where it is the release's default."""
    lines = []
    for entry in chain_parameters(chain):
        lines.append(f"  {entry['name']}: {entry['type']}{'' if entry['enabled'] else ' (disabled)'}")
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
