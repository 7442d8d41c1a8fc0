"""The filter catalogue behind ``scanbatch filters``: every type, its parameters and its differences."""

from __future__ import annotations

import difflib
import inspect
import math
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.filters.params import REQUIRED, default_of, field_type, parameters
from scanbatch.filters.registry import registered
from scanbatch.flavour import FLAVOURS, ROS1, ROS2

RELEASES = {ROS1: "Noetic", ROS2: "ROS 2"}


def plain(value: Any) -> Any:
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
                    "defaults": {flavour: plain(default_of(field, flavour)) for flavour in FLAVOURS},
                    "releases": list(meta["flavours"]),
                    "minimum": meta["minimum"],
                    "maximum": meta["maximum"],
                    "doc": meta["doc"],
                }
            )
        entries.append(
            {
                "type": type_name,
                "purpose": next(iter((inspect.getdoc(cls) or "").splitlines()), ""),
                "parameters": params,
                "differences": cls.differences,
                "stateful": cls.stateful,
                "reconfigurable": list(cls.reconfigurable),  # taken at run time (--replay-params)
                "reconfigurable_ros2": list(cls.reconfigurable_ros2),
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
        if entry["reconfigurable"]:
            names = ", ".join(entry["reconfigurable"]) + "".join(f", {n} (ROS 2)" for n in entry["reconfigurable_ros2"])
            lines.append(f"  Taken at run time (dynamic_reconfigure; --replay-params): {names}")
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
