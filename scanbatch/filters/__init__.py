"""The laser_filters filters; importing this package registers every one of them."""

from scanbatch.filters import intensity, range, shadows, speckle  # noqa: F401
