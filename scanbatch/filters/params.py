"""Filter parameters: declared as dataclass fields, validated once when a chain is configured.

Types follow ros/filters' ``FilterBase::getParam``: in ROS1 a float parameter takes a YAML int or float;
in ROS 2 it takes only a float (getParam declares each parameter with the type of its default, and
rclcpp refuses an override of another type, so the node fails to configure). An int parameter takes
only an int, a bool only true/false. Where the C++ keeps its default silently on a wrong type,
scanbatch refuses the chain with the filter, the parameter and the line. A value the C++ clamps into
its range (``param(clamp=...)``) is clamped likewise, with a warning.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from collections.abc import Callable, Mapping
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.filters.notes import collected, warn
from scanbatch.filters.spec import FilterSpec
from scanbatch.flavour import FLAVOURS, ROS1, ROS2, Flavour

REQUIRED: Any = object()
_SAME: Any = object()


def param(
    default: Any = REQUIRED,
    doc: str = "",
    *,
    ros2: Any = _SAME,
    minimum: float | None = None,
    maximum: float | None = None,
    flavours: tuple[Flavour, ...] = FLAVOURS,
    convert: Callable[[Any], Any] | dict[Flavour, Callable[[Any], Any]] | None = None,
    clamp: str = "",
) -> Any:
    """A filter parameter: its ROS1 default (``ros2=`` when ROS 2's differs), limits and documentation.

    ``convert`` takes the raw YAML value and returns the parameter's value or raises ValueError with
    the reason; it replaces the type check (a dict of them gives each flavour its own). ``flavours``
    lists the releases that have the parameter. A value outside ``minimum``..``maximum`` is refused,
    unless ``clamp`` says why the C++ clamps it (then it is clamped, with a warning; NaN is refused).
    """
    metadata = {
        "defaults": {ROS1: default, ROS2: default if ros2 is _SAME else ros2},
        "doc": doc,
        "minimum": minimum,
        "maximum": maximum,
        "flavours": flavours,
        "convert": convert,
        "clamp": clamp,
    }
    if default is REQUIRED:
        return dataclasses.field(default=None, metadata=metadata)
    if isinstance(default, list | dict):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def parameters(params_class: type) -> list[dataclasses.Field[Any]]:
    return list(dataclasses.fields(params_class))


def field_type(field: dataclasses.Field[Any], params_class: type) -> Any:
    return typing.get_type_hints(params_class)[field.name]


def default_of(field: dataclasses.Field[Any], flavour: Flavour) -> Any:
    return field.metadata["defaults"][flavour]


def build_params(params_class: type, spec: FilterSpec, flavour: Flavour) -> Any:
    """Validate ``spec.params`` against ``params_class`` for ``flavour``; return the dataclass instance."""
    fields = {f.name: f for f in parameters(params_class)}
    hints = typing.get_type_hints(params_class)
    for name in spec.params:
        if name not in fields:
            close = difflib.get_close_matches(str(name), fields, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f" (it has {', '.join(fields) or 'none'})"
            raise ScanbatchError(
                f"{spec.where(name)}: filter {spec.name!r} ({spec.type}) has no parameter {name!r}{hint}"
            )
    values = {}
    for name, field in fields.items():
        meta = field.metadata
        if name in spec.params:
            if flavour not in meta["flavours"]:
                other = "ROS1 (Noetic)" if ROS1 in meta["flavours"] else "ROS 2"
                raise ScanbatchError(
                    f"{spec.where(name)}: filter {spec.name!r}: {name!r} exists only in the {other} "
                    f"{spec.type.split('/')[-1]}; this chain is read as {flavour} (see --compat)"
                )
            raw = spec.params[name]
            try:
                with collected() as notes:  # from a nested chain: said again with its filter and parameter
                    values[name] = _check(raw, hints[name], meta, flavour)
            except ValueError as err:
                raise ScanbatchError(f"{spec.where(name)}: filter {spec.name!r}: parameter {name!r} {err}") from None
            for note in notes:
                warn(f"{spec.where(name)}: filter {spec.name!r}: parameter {name!r}: {note}")
            if meta["clamp"] and values[name] != raw:
                taken = f"{name} {raw!r} is taken as {values[name]!r}"
                warn(f"{spec.where(name)}: filter {spec.name!r}: {taken}: {meta['clamp']}")
        else:
            default = default_of(field, flavour)
            if default is REQUIRED:
                raise ScanbatchError(f"{spec.where()}: filter {spec.name!r} ({spec.type}) needs parameter {name!r}")
            values[name] = default
    try:
        return params_class(**values)
    except ValueError as err:  # a check across parameters, in the class's __post_init__
        raise ScanbatchError(f"{spec.where()}: filter {spec.name!r} ({spec.type}) {err}") from None


def _check(value: Any, kind: Any, meta: Mapping[str, Any], flavour: Flavour) -> Any:
    if (convert := meta["convert"]) is not None:
        return convert[flavour](value) if isinstance(convert, dict) else convert(value)
    if kind == float | None:  # an optional number: YAML null (~) keeps the C++ behaviour
        if value is None:
            return None
        kind = float
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"must be true or false, not {value!r}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            hint = f" (write {int(value)})" if isinstance(value, float) and value.is_integer() else ""
            raise ValueError(f"must be an integer, not {value!r}{hint}")
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"must be a number, not {value!r}")
        if flavour == ROS2 and isinstance(value, int):
            raise ValueError(
                f"must be a double in a ROS 2 chain, not the integer {value} (write {value}.0: ROS 2 declares "
                "it a double and its node fails to configure on an integer)"
            )
        try:
            value = float(value)
        except OverflowError:
            raise ValueError(f"is too large for a number ({str(value)[:20]}...)") from None
    elif kind is str and not isinstance(value, str):
        raise ValueError(f"must be a string, not {value!r}")
    lo, hi = meta["minimum"], meta["maximum"]
    if meta["clamp"] and not math.isnan(value):
        if lo is not None and value < lo:
            return type(value)(lo)
        return type(value)(hi) if hi is not None and value > hi else value
    if (lo is not None and not value >= lo) or (hi is not None and not value <= hi):
        span = (
            f"between {lo} and {hi}"
            if lo is not None and hi is not None
            else (f"at least {lo}" if lo is not None else f"at most {hi}")
        )
        raise ValueError(f"must be {span}, not {value!r}")
    return value


def finite(value: Any) -> float:
    """A ``convert`` for numbers that must be finite."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"must be a finite number, not {value!r}")
    return float(value)
