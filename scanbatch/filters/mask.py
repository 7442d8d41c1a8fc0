"""LaserScanMaskFilter: blank fixed beam indices, chosen per frame id."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.params import param
from scanbatch.flavour import ROS1, ROS2, Flavour
from scanbatch.scan import ScanBatch

#: A mask: inclusive (first, last) index spans (a single index i is (i, i)).
Spans = tuple[tuple[int, int], ...]


def _index(item: Any, flavour: str, extension: bool = False) -> int:
    """One mask index as the C++ reads it: an int in Noetic (XmlRpc), a double cast to int in ROS 2.

    ``extension``: a bound of an index range (scanbatch's own), which takes an int in either flavour.
    """
    if isinstance(item, bool) or not isinstance(item, int | float):
        raise ValueError(f"holds {item!r}; an index is a number")
    if isinstance(item, int):
        if flavour == ROS2 and not extension:
            raise ValueError(
                f"holds the integer {item}: ROS 2 reads mask indices as doubles (write {item}.0: its node fails "
                "to configure on an integer list)"
            )
        return item
    if flavour == ROS1:
        hint = f" (write {int(item)})" if item.is_integer() else ""
        raise ValueError(f"holds {item!r}: Noetic reads mask indices as integers{hint}")
    if not math.isfinite(item):
        raise ValueError(f"holds {item!r}; an index is a finite number")
    return int(item)  # static_cast<int>: truncation toward zero, as the C++ does


def _spans(items: Any, frame: str, flavour: str) -> Spans:
    if not isinstance(items, list):
        raise ValueError(f"for frame {frame!r} must be a list of beam indices, not {items!r}")
    spans = []
    for item in items:
        try:
            if isinstance(item, list):  # extension: [first, last], inclusive
                if len(item) != 2:
                    raise ValueError(f"holds {item!r}; a range of indices is [first, last]")
                first, last = (_index(i, flavour, extension=True) for i in item)
                if first > last:
                    raise ValueError(f"holds the range {item!r}, whose first index is after its last")
                spans.append((first, last))
            else:
                i = _index(item, flavour)
                spans.append((i, i))
        except ValueError as err:
            raise ValueError(f"for frame {frame!r} {err}") from None
    return tuple(spans)


def _masks(value: Any, flavour: str) -> dict[str, Spans]:
    if not isinstance(value, dict):
        kind = "a list" if isinstance(value, list) else repr(value)
        raise ValueError(f"must map each frame_id to a list of beam indices ({{laser: [0, 1, 2]}}), not {kind}")
    masks = {}
    for frame, items in value.items():
        if not isinstance(frame, str):
            raise ValueError(f"has the key {frame!r}; frame ids are strings")
        masks[frame] = _spans(items, frame, flavour)
    if flavour == ROS2 and not masks:
        raise ValueError("is empty: the ROS 2 filter fails to configure without a mask")
    return masks


@dataclass(frozen=True, kw_only=True)
class MaskParams:
    masks: Mapping[str, Spans] = param(
        doc="{frame_id: [index, ...]}: the beams to blank in scans of that frame. An entry may be an inclusive "
        "range [first, last] (scanbatch extension). Noetic wants integer indices; ROS 2 wants doubles (100.0) "
        "and truncates them to integers. Indices outside the scan are ignored.",
        convert={ROS1: lambda v: _masks(v, ROS1), ROS2: lambda v: _masks(v, ROS2)},
    )
    replacement_value: float = param(math.nan, "value written at the masked beams (scanbatch extension)")


class LaserScanMaskFilter(ScanFilter):
    """Set the ranges at fixed beam indices to NaN, with one list of indices per frame id.

    Scans whose frame id has no mask pass unchanged (the C++ warns on each). The C++ skips indices
    above the beam count (negative ones wrap to huge unsigned values and are skipped too), but its
    guard is ``index > len``, so an index equal to the beam count writes one past the end of the
    array; scanbatch ignores every index outside ``[0, beams)``.
    """

    type_names = ("laser_filters/LaserScanMaskFilter",)
    Params = MaskParams
    differences = (
        "An index equal to the beam count is ignored (the C++ writes one past the end of the ranges). "
        "Extensions: an inclusive range [first, last] may stand among the indices (negative and out-of-scan parts "
        "are ignored, like single indices), and replacement_value (default NaN) sets the value written. "
        "Noetic: masks must be a map (a list fails configure) and indices must be integers; an entry that is not "
        "a list, which the C++ silently ignores, is refused. ROS 2: indices are doubles truncated to integers (the "
        "C++ reads masks.<frame_id> as a double array and fails on integers, so 100 is refused with the hint to "
        "write 100.0; the bounds of a range may be integers), and a chain "
        "without any mask fails configure, as in the C++. Scans of a frame without a mask pass unchanged and "
        "silently (the C++ logs a warning for each)."
    )

    def __init__(self, params: MaskParams, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        self._columns: dict[tuple[str, int], np.ndarray] = {}

    def columns(self, frame: str, beams: int) -> np.ndarray:
        """The beam indices the mask of ``frame`` blanks in a scan of ``beams`` beams (sorted, unique)."""
        key = (frame, beams)
        if key not in self._columns:
            hit = np.zeros(beams, bool)
            for first, last in self.params.masks[frame]:
                hit[max(first, 0) : max(min(last + 1, beams), 0)] = True
            self._columns[key] = np.flatnonzero(hit)
        return self._columns[key]

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        masks = self.params.masks
        groups = batch.frame_groups()
        value = np.float32(self.params.replacement_value)
        out = None
        for frame, rows in groups:
            if frame not in masks:
                continue
            cols = self.columns(frame, batch.beams)
            if not cols.size:
                continue
            if out is None:
                out = batch.ranges.copy()
            if len(groups) == 1:  # every scan of the batch
                out[:, cols] = value
            else:
                out[np.ix_(rows, cols)] = value
        return batch if out is None else batch.replace(ranges=out)
