"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import angular_bounds, intensity, range, sector  # noqa: F401
