"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import blob, intensity, interpolation, mask, range  # noqa: F401
