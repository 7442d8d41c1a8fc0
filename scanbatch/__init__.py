"""scanbatch: run laser_filters chains over the LaserScans inside robot recordings."""

__version__ = "0.1.0"
