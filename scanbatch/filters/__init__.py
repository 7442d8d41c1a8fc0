"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import array, binning, intensity, range, spatial_median  # noqa: F401
