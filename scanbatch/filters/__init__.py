"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import (  # noqa: F401
    angular_bounds,
    array,
    binning,
    blob,
    box,
    footprint,
    intensity,
    interpolation,
    mask,
    polygon,
    range,
    sector,
    shadows,
    spatial_median,
    speckle,
)
