"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import box, footprint, intensity, polygon, range  # noqa: F401
