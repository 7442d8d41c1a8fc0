"""The laser_filters releases a chain behaves as: ``ros1`` (Noetic) and ``ros2`` (the newest ROS 2 release).

A chain file's layout implies one (see scanbatch.chain.layout), ``--compat`` overrides it; parameter types,
defaults and a few behaviours of the filters follow it.
"""

from __future__ import annotations

from typing import Final, Literal

Flavour = Literal["ros1", "ros2"]

ROS1: Final = "ros1"
ROS2: Final = "ros2"
FLAVOURS: Final[tuple[Flavour, Flavour]] = (ROS1, ROS2)
