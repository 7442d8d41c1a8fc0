"""The small protocol every scan filter follows."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from scanbatch.flavour import Flavour
from scanbatch.scan import ScanBatch

#: The most beams a filter's parameters may ask for (bins, windows): more than any laser gives, and a scan of
#: them still fits the memory bound (README, "Memory"); the C++ would allocate them as well.
MAX_BEAMS = 1 << 20


@dataclass
class FilterContext:
    """What a filter may need beyond the scans: the recording's transforms (frame-aware filters).

    ``tf`` is a scanbatch.tf.buffer.TransformBuffer, or None when no transforms are at hand (then a
    frame-aware filter can only look up a frame into itself). ``tf_as_of`` (int64, by the scans'
    ``index``, or None) is the buffer version at which each scan's "latest" (time 0) lookups are made.
    """

    tf: Any = None
    tf_as_of: Any = None


class ScanFilter:
    """A laser_filters filter over a ScanBatch.

    Subclasses set ``type_names`` (the laser_filters type strings they answer to), ``Params`` (a
    kw-only dataclass of ``param`` fields) and implement ``update``. ``update`` returns a new batch
    and never writes into the arrays it was given; a scan whose C++ ``update()`` would return false
    is marked with ``batch.failed(mask)``. Temporal filters keep their history on the instance
    (``stateful = True``), so results never depend on how scans are batched. ``differences`` says
    where the behaviour departs from the C++ package, for ``scanbatch filters``.

    A filter whose output beam count differs from scan to scan (LaserScanAngularBoundsFilter) returns
    a list of batches instead: consecutive runs of its input, in order, that together hold every scan
    (see ``FilterChain.runs``).

    ``reconfigurable`` names the parameters the C++ filter takes while it runs (its Noetic ``cfg/*.cfg``,
    dynamic_reconfigure); ``reconfigure`` takes new values of them as the C++ callback does.
    """

    type_names: ClassVar[tuple[str, ...]] = ()
    Params: ClassVar[type]
    stateful: ClassVar[bool] = False
    differences: ClassVar[str] = ""
    reconfigurable: ClassVar[tuple[str, ...]] = ()
    reconfigurable_ros2: ClassVar[tuple[str, ...]] = ()  # more that ROS 2's callback takes

    def __init__(self, params: Any, flavour: Flavour) -> None:
        self.params = params
        self.flavour = flavour

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch | list[ScanBatch]:
        raise NotImplementedError

    def output_beams(self, beams: int) -> int:
        """The beam count of this filter's output for scans of ``beams`` beams, at most (for the memory a batch
        needs; LaserScanBinningFilter's is num_bins)."""
        return beams

    def tf_frames(self) -> tuple[str, ...]:
        """The frames this filter looks the scans' transforms up into; () for filters that need no tf.

        The pipeline holds a batch back until the recording's transforms can answer for these frames.
        """
        return ()

    def runtime_parameters(self) -> tuple[str, ...]:
        """The ``reconfigurable`` parameters this filter's release has (scanbatch's ROS 2 model lacks a few)."""
        fields = {f.name: f for f in dataclasses.fields(self.params)}
        names = (*self.reconfigurable, *(self.reconfigurable_ros2 if self.flavour == "ros2" else ()))
        return tuple(n for n in names if n in fields and self.flavour in fields[n].metadata["flavours"])

    def reconfigure(self, values: Mapping[str, Any]) -> dict[str, str]:
        """Take the values of one reconfigure call from the next scan on, as the C++ callback takes them (Noetic:
        the whole config, every parameter of the .cfg; ROS 2: the parameters set). Returns the parameters not
        taken, and why (a name that is not a run-time parameter, a value of the wrong type, a value scanbatch
        cannot run); the others are taken even so.

        By default the values replace the old ones (the C++ ``config_ = config``); filters whose callback does
        more (recomputes tables, rebuilds a validator) do it in ``reconfigured``.
        """
        runtime = self.runtime_parameters()
        hints = typing.get_type_hints(type(self.params))
        taken: dict[str, Any] = {}
        refused: dict[str, str] = {}
        for name, value in values.items():
            if name not in runtime:
                kind = self.type_names[0].split("/")[-1] if self.type_names else type(self).__name__
                field = next((f for f in dataclasses.fields(self.params) if f.name == name), None)
                refused[name] = (
                    f"the {self.flavour} {kind} has no parameter {name}"
                    if field is None or self.flavour not in field.metadata["flavours"]
                    else "not a parameter the C++ filter takes at run time"
                )
            elif (why := _wrong_type(value, hints[name]) or self.refuse(name, value)) is not None:
                refused[name] = why
            else:
                taken[name] = float(value) if hints[name] is float else value
        if taken:
            self.params = dataclasses.replace(self.params, **taken)
            self.reconfigured(frozenset(taken))
        return refused

    def refuse(self, name: str, value: Any) -> str | None:
        """Why a run-time value cannot be taken (scanbatch cannot run it), or None."""
        return None

    def reconfigured(self, names: frozenset[str]) -> None:
        """After ``reconfigure`` took new values of ``names``: what the C++ callback does beyond storing them."""


def _wrong_type(value: Any, kind: Any) -> str | None:
    """Why ``value`` is not of a parameter's type (a double takes an int, as the C++ types it), or None."""
    if kind is bool:
        ok = isinstance(value, bool)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind) if isinstance(kind, type) else False
    return None if ok else f"{value!r} is not of the parameter's type ({getattr(kind, '__name__', kind)})"


def at_most(threshold: float) -> np.float32:
    """The float32 ``t`` with ``r <= t`` exactly when ``r <= threshold`` for every float32 ``r``.

    The C++ compares float ranges with double thresholds; rounding the threshold to float32 would move
    values that sit next to it across the boundary, so round it down instead (and up in ``at_least``).
    """
    t = np.float32(threshold)
    return np.nextafter(t, np.float32(-np.inf)) if float(t) > threshold else t


def at_least(threshold: float) -> np.float32:
    """The float32 ``t`` with ``r >= t`` exactly when ``r >= threshold`` for every float32 ``r``."""
    t = np.float32(threshold)
    return np.nextafter(t, np.float32(np.inf)) if float(t) < threshold else t
