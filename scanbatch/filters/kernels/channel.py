"""ros/filters' multi-channel float filters (temporal median and mean) and the chains that hold them.

LaserArrayFilter and LaserMedianFilter run one ``MultiChannelFilterChain<float>`` over the ranges and
one over the intensities, with one channel per beam. A float chain loads only the two float
multi-channel plugins of ros/filters (``default_plugins.xml``): MultiChannelMedianFilterFloat and
MultiChannelMeanFilterFloat. Each keeps the last ``number_of_observations`` inputs in a
``RealtimeCircularBuffer``, oldest first; until it is full, the window is what it has seen so far.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from scanbatch.errors import ScanbatchError
from scanbatch.filters.kernels.pairs import blocks
from scanbatch.filters.kernels.wirth import median_rank, select
from scanbatch.filters.params import REQUIRED, build_params, param
from scanbatch.filters.spec import FilterSpec, parse_filter_list
from scanbatch.flavour import ROS1

#: Type-name prefixes a chain may use: ros/filters' own, and laser_filters' (its examples write that).
PREFIXES = ("filters/", "laser_filters/", "")
#: ros/filters plugins that exist but cannot load into a float chain (another base class).
OTHER_PLUGINS = (
    "MultiChannelMedianFilterDouble",
    "MultiChannelMeanFilterDouble",
    "MultiChannelIncrementFilterInt",
    "MultiChannelTransferFunctionFilterDouble",
    "MedianFilterFloat",
    "MedianFilterDouble",
    "MeanFilterFloat",
    "MeanFilterDouble",
    "IncrementFilterInt",
    "TransferFunctionFilterDouble",
    "ParamTest",
)


#: The window's limits: the C++ allocates its circular buffer whole, scanbatch holds what it has seen of it
#: (README, "Memory"); a window of a few scans is what the filter is for.
MAX_OBSERVATIONS = 1000
HISTORY_BYTES = 64 << 20


def _anything(value: Any) -> Any:
    return value


@dataclass(frozen=True, kw_only=True)
class WindowParams:
    number_of_observations: int = param(
        REQUIRED,
        f"scans in the window (the circular buffer's capacity; at most {MAX_OBSERVATIONS}, and at most "
        f"{HISTORY_BYTES >> 20} MB of scans held)",
        minimum=1,
        maximum=MAX_OBSERVATIONS,
    )
    unused: object = param(
        None,
        "carried by the laser_filters examples (`unused: 10`); accepted and ignored, as the C++ never reads it",
        convert=_anything,
    )


class WindowFilter:
    """A ros/filters multi-channel filter over the last ``number_of_observations`` inputs, per channel.

    ``update`` takes the next inputs as rows of ``(n, channels)`` float32 and returns one output row
    each; the history carries over to the next call, so how inputs are split into calls does not
    matter. ``reset`` forgets it (the C++ reconfigures the chain when the beam count changes).
    """

    name: ClassVar[str]

    def __init__(self, params: WindowParams) -> None:
        self.size = params.number_of_observations
        self.reset()

    def reset(self) -> None:
        self._history: np.ndarray | None = None  # the last size-1 inputs (fewer after a reset)

    def update(self, data: np.ndarray) -> np.ndarray:
        n, channels = data.shape
        size = self.size
        if size == 1:
            return self.combine([data])
        if (size - 1) * channels * data.itemsize > HISTORY_BYTES:
            raise ScanbatchError(
                f"{self.name}: a window of {size} scans of {channels} values holds more than {HISTORY_BYTES >> 20} MB "
                "(the memory bound); lower number_of_observations"
            )
        history = self._history if self._history is not None else data[:0]
        if history.shape[1] != channels:
            raise ValueError(f"{self.name}: {channels} channels, history has {history.shape[1]}")
        seen = np.concatenate([history, data])  # output t's window ends at row len(history) + t
        self._history = seen[-(size - 1) :].copy()
        start = len(history) - (size - 1)  # where output 0's full window would start (< 0: not yet full)
        head = min(n, -start) if start < 0 else 0  # outputs whose window is still filling up
        parts = [self.combine(list(seen[: len(history) + t + 1]))[None] for t in range(head)]
        if n > head:  # full windows: output t holds seen[start + t .. start + t + size - 1]
            first = start + head
            parts.append(self.combine([seen[first + j : first + j + n - head] for j in range(size)]))
        if len(parts) == 1:
            return parts[0]
        return np.concatenate(parts) if parts else data.copy()

    def combine(self, window: list[np.ndarray]) -> np.ndarray:
        """The outputs for windows given as their elements, oldest first (arrays of one shape)."""
        raise NotImplementedError


class WindowMedian(WindowFilter):
    """filters/MultiChannelMedianFilterFloat: Wirth's kth_smallest of each channel's window (lower median)."""

    name = "MultiChannelMedianFilterFloat"

    def combine(self, window: list[np.ndarray]) -> np.ndarray:
        return select(window, median_rank(len(window)))


class WindowMean(WindowFilter):
    """filters/MultiChannelMeanFilterFloat: float sum of each channel's window, oldest first, over its length."""

    name = "MultiChannelMeanFilterFloat"

    def combine(self, window: list[np.ndarray]) -> np.ndarray:
        total = np.zeros_like(window[0])  # data_out = 0, then += each row, in float as the C++ does
        length = np.float32(len(window))
        with np.errstate(invalid="ignore"):  # inf + -inf is NaN, as in the C++
            for part in blocks(len(total), int(np.prod(total.shape[1:]))):  # the block stays in cache through the sum
                block = total[part]
                for row in window:
                    block += row[part]
                block /= length
        return total


FILTERS: dict[str, type[WindowFilter]] = {cls.name: cls for cls in (WindowMedian, WindowMean)}


@dataclass(frozen=True)
class WindowSpec:
    """One validated filter of a nested chain."""

    name: str
    kind: type[WindowFilter]
    params: WindowParams


class WindowChain:
    """A MultiChannelFilterChain<float>: its filters run in turn, each on the previous one's output."""

    def __init__(self, specs: tuple[WindowSpec, ...]) -> None:
        self.filters = [spec.kind(spec.params) for spec in specs]

    def reset(self) -> None:
        for f in self.filters:
            f.reset()

    def update(self, data: np.ndarray) -> np.ndarray:
        for f in self.filters:
            data = f.update(data)
        return data


def chain_param(value: Any) -> tuple[WindowSpec, ...]:
    """A ``param(convert=...)`` for a nested chain: a ROS1 list or a ROS 2 ``{filter1: ...}`` mapping."""
    if value is None:
        raise ValueError("must be a list of filters, not null")
    try:
        specs = parse_filter_list(value, "", "filter chain")
        chain = tuple(_window_spec(spec) for spec in specs if spec.enabled)
    except ScanbatchError as err:
        raise ValueError(f"holds a bad filter: {_line_first(str(err))}") from None
    names = [spec.name for spec in specs]
    if duplicate := next((name for name in names if names.count(name) > 1), None):
        raise ValueError(f"has two filters named {duplicate!r} (the C++ chain refuses that)")
    return chain


def _window_spec(spec: FilterSpec) -> WindowSpec:
    kind = _filter_type(spec)
    return WindowSpec(spec.name, kind, build_params(WindowParams, spec, ROS1))


def _filter_type(spec: FilterSpec) -> type[WindowFilter]:
    for prefix in PREFIXES:
        if spec.type.startswith(prefix) and spec.type[len(prefix) :] in FILTERS:
            return FILTERS[spec.type[len(prefix) :]]
    known = ", ".join(f"filters/{name}" for name in FILTERS)
    bare = spec.type.split("/")[-1]
    if bare in OTHER_PLUGINS:
        reason = f"{spec.type} is not a multi-channel float filter; a float chain loads only {known}"
    else:
        close = difflib.get_close_matches(bare, FILTERS, n=1, cutoff=0.6)
        hint = f"; did you mean 'filters/{close[0]}'?" if close else f" (a float chain loads {known})"
        reason = f"unknown type {spec.type!r}{hint}"
    raise ScanbatchError(f"{spec.where()}: filter {spec.name!r}: {reason}")


def _line_first(message: str) -> str:
    """':12: text' (a nested spec has no file of its own) as 'line 12: text'."""
    return re.sub(r"^:(\d+): ", r"line \1: ", message).removeprefix(": ")
