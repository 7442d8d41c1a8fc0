"""laser_filters type names -> filter classes, and building configured filters from specs."""

from __future__ import annotations

import difflib
from typing import TYPE_CHECKING

from scanbatch.chain.config import FilterSpec
from scanbatch.chain.params import build_params
from scanbatch.errors import ScanbatchError

if TYPE_CHECKING:
    from scanbatch.filters.base import ScanFilter

_REGISTRY: dict[str, type[ScanFilter]] = {}


def register(cls: type[ScanFilter]) -> type[ScanFilter]:
    """Class decorator: make a filter available under each of its ``type_names``."""
    for name in cls.type_names:
        _REGISTRY[name] = cls
    return cls


def registered() -> dict[str, type[ScanFilter]]:
    """Every registered type name and its class, in name order."""
    import scanbatch.filters  # noqa: F401  (registers the filters)

    return dict(sorted(_REGISTRY.items()))


def filter_class(spec: FilterSpec) -> type[ScanFilter]:
    known = registered()
    if spec.type in known:
        return known[spec.type]
    close = difflib.get_close_matches(spec.type, known, n=1, cutoff=0.6)
    if not close:
        bare = {name.split("/")[-1]: name for name in known}
        close = [bare[m] for m in difflib.get_close_matches(spec.type.split("/")[-1], bare, n=1, cutoff=0.6)]
    hint = f"; did you mean {close[0]!r}?" if close else " (see `scanbatch filters`)"
    raise ScanbatchError(f"{spec.where()}: filter {spec.name!r} has unknown type {spec.type!r}{hint}")


def build_filter(spec: FilterSpec, flavour: str) -> ScanFilter:
    """A configured filter for ``spec``, read as ``flavour`` (ros1 or ros2).

    A filter's constructor raises ValueError for parameters that are valid one by one but not together.
    """
    cls = filter_class(spec)
    params = build_params(cls.Params, spec, flavour)
    try:
        return cls(params, flavour)
    except ValueError as err:
        raise ScanbatchError(f"{spec.where()}: filter {spec.name!r} ({spec.type}): {err}") from None
