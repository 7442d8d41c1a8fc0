"""laser_filters type names -> filter classes, and building configured filters from specs.

The built-in filters are listed here (imported on first use, so that loading a chain's YAML costs nothing
more); they know nothing of this table. ``register`` adds a filter class of one's own.
"""

from __future__ import annotations

import difflib

from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import ScanFilter
from scanbatch.filters.params import build_params
from scanbatch.filters.spec import FilterSpec
from scanbatch.flavour import flavour_of

_REGISTRY: dict[str, type[ScanFilter]] = {}
_ADDED: dict[str, type[ScanFilter]] = {}  # by register(), over the built-in ones


def _built_in() -> tuple[type[ScanFilter], ...]:
    from scanbatch.filters.angular_bounds import LaserScanAngularBoundsFilter, LaserScanAngularBoundsFilterInPlace
    from scanbatch.filters.array import LaserArrayFilter, LaserMedianFilter
    from scanbatch.filters.binning import LaserScanBinningFilter
    from scanbatch.filters.blob import ScanBlobFilter
    from scanbatch.filters.box import LaserScanBoxFilter
    from scanbatch.filters.footprint import LaserScanFootprintFilter
    from scanbatch.filters.intensity import LaserScanIntensityFilter
    from scanbatch.filters.interpolation import InterpolationFilter
    from scanbatch.filters.mask import LaserScanMaskFilter
    from scanbatch.filters.polygon import LaserScanPolygonFilter, StaticLaserScanPolygonFilter
    from scanbatch.filters.range import LaserScanRangeFilter
    from scanbatch.filters.sector import LaserScanSectorFilter
    from scanbatch.filters.shadows import ScanShadowsFilter
    from scanbatch.filters.spatial_median import LaserScanMedianSpatialFilter
    from scanbatch.filters.speckle import LaserScanSpeckleFilter

    return (
        LaserScanAngularBoundsFilter,
        LaserScanAngularBoundsFilterInPlace,
        LaserArrayFilter,
        LaserMedianFilter,
        LaserScanBinningFilter,
        ScanBlobFilter,
        LaserScanBoxFilter,
        LaserScanFootprintFilter,
        LaserScanIntensityFilter,
        InterpolationFilter,
        LaserScanMaskFilter,
        LaserScanPolygonFilter,
        StaticLaserScanPolygonFilter,
        LaserScanRangeFilter,
        LaserScanSectorFilter,
        ScanShadowsFilter,
        LaserScanMedianSpatialFilter,
        LaserScanSpeckleFilter,
    )


def register(cls: type[ScanFilter]) -> type[ScanFilter]:
    """Class decorator: make a filter of one's own available under each of its ``type_names``."""
    for name in cls.type_names:
        _ADDED[name] = cls
    _REGISTRY.clear()
    return cls


def registered() -> dict[str, type[ScanFilter]]:
    """Every registered type name and its class, in name order."""
    if not _REGISTRY:
        known = {name: cls for cls in _built_in() for name in cls.type_names}
        _REGISTRY.update(sorted({**known, **_ADDED}.items()))
    return dict(_REGISTRY)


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
    release = flavour_of(flavour)
    cls = filter_class(spec)
    params = build_params(cls.Params, spec, release)
    try:
        return cls(params, release)
    except ValueError as err:
        raise ScanbatchError(f"{spec.where()}: filter {spec.name!r} ({spec.type}): {err}") from None
