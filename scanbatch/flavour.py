"""The laser_filters releases a chain behaves as: ``ros1`` (Noetic) and ``ros2`` (the newest ROS 2 release).

A chain file's layout implies one (see scanbatch.chain.layout), ``--compat`` overrides it; parameter types,
defaults and a few behaviours of the filters follow it.
"""

from __future__ import annotations

from typing import Final, Literal

from scanbatch.errors import ScanbatchError

Flavour = Literal["ros1", "ros2"]

ROS1: Final[Literal["ros1"]] = "ros1"
ROS2: Final[Literal["ros2"]] = "ros2"
FLAVOURS: Final[tuple[Flavour, Flavour]] = (ROS1, ROS2)


def flavour_of(name: str) -> Flavour:
    """``name`` as a Flavour (a chain's ``--compat``), or a ScanbatchError."""
    for flavour in FLAVOURS:
        if name == flavour:
            return flavour
    raise ScanbatchError(f"unknown laser_filters release {name!r} (want {' or '.join(FLAVOURS)})")
